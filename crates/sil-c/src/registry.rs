//! Open clients by handle number: a C caller holds an `int32_t`, never a pointer, so a bad
//! or closed handle is an error code, not undefined behaviour.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use dct_signals::Frame;
use dct_sil::SilClient;

/// One open client and what the C side reads from it.
pub struct Entry {
    pub client: SilClient,
    /// The frames of the current step not yet read with `dct_sil_recv`.
    pub frames: VecDeque<Frame>,
    pub last_error: String,
}

#[derive(Default)]
struct Registry {
    next: i32,
    open: HashMap<i32, Arc<Mutex<Entry>>>,
}

static REGISTRY: Mutex<Option<Registry>> = Mutex::new(None);
/// The last error of a call that had no valid handle (open, bad handle).
static GLOBAL_ERROR: Mutex<String> = Mutex::new(String::new());

/// A lock that survives a panic elsewhere (every panic is caught at the boundary).
pub fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

pub fn insert(client: SilClient) -> i32 {
    let mut reg = lock(&REGISTRY);
    let reg = reg.get_or_insert_with(Registry::default);
    // Handles are positive and never reused within a process.
    reg.next = reg.next.checked_add(1).unwrap_or(1);
    let h = reg.next;
    let entry = Entry {
        client,
        frames: VecDeque::new(),
        last_error: String::new(),
    };
    reg.open.insert(h, Arc::new(Mutex::new(entry)));
    h
}

pub fn get(h: i32) -> Option<Arc<Mutex<Entry>>> {
    lock(&REGISTRY).as_ref()?.open.get(&h).cloned()
}

pub fn remove(h: i32) -> bool {
    lock(&REGISTRY)
        .as_mut()
        .is_some_and(|r| r.open.remove(&h).is_some())
}

pub fn set_global_error(message: String) {
    *lock(&GLOBAL_ERROR) = message;
}

pub fn global_error() -> String {
    lock(&GLOBAL_ERROR).clone()
}
