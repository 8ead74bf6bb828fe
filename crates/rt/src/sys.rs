//! The executive's system calls, each behind a safe function. rustix covers all but one:
//! the thread id, the kernel's release and version, CPU affinity and mlockall go through it
//! without unsafe code. Neither rustix nor nix has `pthread_setschedparam` (or
//! `sched_setscheduler`): [`set_fifo`] is the crate's one `unsafe` block, wrapped and
//! commented. `cpus_online` reads what glibc's `sysconf(_SC_NPROCESSORS_ONLN)` reads.

use rustix::thread::{sched_getaffinity, sched_setaffinity, CpuSet};

/// The calling thread's kernel thread id.
pub fn thread_id() -> i64 {
    i64::from(rustix::thread::gettid().as_raw_pid())
}

/// The kernel's release (`uname -r`) and version (`uname -v`).
pub fn kernel_release_and_version() -> (String, String) {
    let u = rustix::system::uname();
    (
        u.release().to_string_lossy().into_owned(),
        u.version().to_string_lossy().into_owned(),
    )
}

/// CPUs online: the count of `/sys/devices/system/cpu/online` ("0-3,6"), 0 when unreadable.
pub fn cpus_online() -> usize {
    std::fs::read_to_string("/sys/devices/system/cpu/online")
        .map(|s| count_cpu_list(s.trim()))
        .unwrap_or(0)
}

/// The number of CPUs in a kernel CPU list ("0-3,6" is 5).
pub fn count_cpu_list(list: &str) -> usize {
    list.split(',')
        .filter(|r| !r.is_empty())
        .map(|r| match r.split_once('-') {
            Some((a, b)) => match (a.parse::<usize>(), b.parse::<usize>()) {
                (Ok(a), Ok(b)) if b >= a => b - a + 1,
                _ => 0,
            },
            None => usize::from(r.parse::<usize>().is_ok()),
        })
        .sum()
}

/// The CPUs the calling thread may run on, ascending (empty when the kernel says no).
pub fn allowed_cpus() -> Vec<usize> {
    match sched_getaffinity(None) {
        Ok(set) => (0..CpuSet::MAX_CPU).filter(|&c| set.is_set(c)).collect(),
        Err(_) => Vec::new(),
    }
}

/// Pins the calling thread to `cpus` (those past the kernel's CPU set size are ignored).
pub fn pin_current_thread(cpus: &[usize]) -> Result<(), std::io::Error> {
    let mut set = CpuSet::new();
    for &c in cpus.iter().filter(|&&c| c < CpuSet::MAX_CPU) {
        set.set(c);
    }
    sched_setaffinity(None, &set).map_err(std::io::Error::from)
}

/// Locks the process's current and future pages in memory.
pub fn lock_memory() -> Result<(), std::io::Error> {
    use rustix::mm::{mlockall, MlockAllFlags};
    mlockall(MlockAllFlags::CURRENT | MlockAllFlags::FUTURE).map_err(std::io::Error::from)
}

/// Gives the calling thread SCHED_FIFO at `priority`.
#[allow(unsafe_code)]
pub fn set_fifo(priority: u8) -> Result<(), std::io::Error> {
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: pthread_self() is the calling thread; `param` is a valid, initialised
    // sched_param that outlives the call; nothing else is handed to the kernel.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc != 0 {
        return Err(std::io::Error::from_raw_os_error(rc));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_count_like_the_kernel_writes_them() {
        assert_eq!(count_cpu_list("0"), 1);
        assert_eq!(count_cpu_list("0-1"), 2);
        assert_eq!(count_cpu_list("0-3,6,8-9"), 7);
        assert_eq!(count_cpu_list(""), 0);
        assert_eq!(count_cpu_list("x"), 0);
    }

    #[test]
    fn this_machine_answers() {
        assert!(thread_id() > 0);
        assert!(cpus_online() >= 1);
        let allowed = allowed_cpus();
        assert!(!allowed.is_empty() && allowed.len() <= cpus_online().max(allowed.len()));
        let (release, _) = kernel_release_and_version();
        assert!(!release.is_empty());
        // Pinning to what we may already use changes nothing and is always allowed.
        pin_current_thread(&allowed).unwrap();
        assert_eq!(allowed_cpus(), allowed);
    }
}

/// The resource limits the doctor reads.
#[derive(Clone, Copy, Debug)]
pub enum Rlimit {
    /// RLIMIT_RTPRIO: the highest SCHED_FIFO priority an unprivileged process may take.
    Rtprio,
    /// RLIMIT_MEMLOCK: bytes mlockall may lock.
    Memlock,
}

/// The soft limit of `which`; `None` when unlimited.
pub fn soft_rlimit(which: Rlimit) -> Option<u64> {
    let res = match which {
        Rlimit::Rtprio => rustix::process::Resource::Rtprio,
        Rlimit::Memlock => rustix::process::Resource::Memlock,
    };
    rustix::process::getrlimit(res).current
}

/// This process's effective user id.
pub fn effective_uid() -> u32 {
    rustix::process::geteuid().as_raw()
}
