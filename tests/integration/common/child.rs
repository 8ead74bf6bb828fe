//! Child processes the tests start: a signal to one, and a bounded wait for its end (a
//! child that hangs is killed, so a failed test does not leave it running).

use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

/// `kill -SIG pid`; whether kill succeeded (it fails once the child has been reaped).
pub fn signal(child: &Child, sig: &str) -> bool {
    Command::new("kill")
        .args([&format!("-{sig}"), &child.id().to_string()])
        .status()
        .is_ok_and(|s| s.success())
}

/// Polls `child` every 20 ms until it ends, at most `limit`: its exit status, or None when
/// it was still running (then it is killed and reaped).
pub fn wait_or_kill(child: &mut Child, limit: Duration) -> Option<ExitStatus> {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(s) = child.try_wait().expect("try_wait") {
            return Some(s);
        }
        if Instant::now() > deadline {
            kill_and_reap(child);
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// SIGKILL and wait, so that no zombie is left; errors ignored (it may have ended already).
pub fn kill_and_reap(child: &mut Child) {
    let _ = child.kill();
    let _ = child.wait();
}
