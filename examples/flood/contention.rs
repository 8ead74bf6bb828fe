//! Contention on a shared machine: other processes' real-time threads, load average, CPU time.

use std::sync::atomic::Ordering;
use std::sync::Arc;

/// SCHED_FIFO / SCHED_RR threads of other user-space processes, as "comm[pid] FIFO prio".
/// Kernel threads (empty cmdline: migration, irq threads) are the machine's and left out.
pub(crate) fn foreign_rt_threads() -> Vec<String> {
    let me = std::process::id().to_string();
    let mut found = Vec::new();
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return found;
    };
    for p in procs.flatten() {
        let pid = p.file_name().to_string_lossy().into_owned();
        if pid == me || !pid.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let user_space = std::fs::read(p.path().join("cmdline")).is_ok_and(|c| !c.is_empty());
        if !user_space {
            continue;
        }
        let Ok(tasks) = std::fs::read_dir(p.path().join("task")) else {
            continue;
        };
        for t in tasks.flatten() {
            let Ok(stat) = std::fs::read_to_string(t.path().join("stat")) else {
                continue;
            };
            let Some((head, rest)) = stat.rsplit_once(')') else {
                continue;
            };
            let comm = head.split_once('(').map_or("?", |(_, c)| c);
            // After ')': field 3 (state) is index 0; rt_priority is field 40, policy 41.
            let f: Vec<&str> = rest.split_whitespace().collect();
            let policy = match f.get(38).and_then(|v| v.parse::<u32>().ok()) {
                Some(1) => "FIFO",
                Some(2) => "RR",
                _ => continue,
            };
            let prio = f.get(37).copied().unwrap_or("?");
            let entry = format!("{comm}[{pid}] {policy} {prio}");
            if !found.contains(&entry) {
                found.push(entry);
            }
        }
    }
    found
}

/// Samples [`foreign_rt_threads`] every 100 ms until stopped; gives back all it saw.
pub(crate) struct Sampler {
    stop: Arc<std::sync::atomic::AtomicBool>,
    thread: std::thread::JoinHandle<Vec<String>>,
}

impl Sampler {
    pub(crate) fn start() -> std::io::Result<Self> {
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let stop_in = stop.clone();
        let thread = std::thread::Builder::new()
            .name("rt-sampler".into())
            .spawn(move || {
                let mut seen: Vec<String> = Vec::new();
                loop {
                    for e in foreign_rt_threads() {
                        // The same thread seen again: keep one entry per process and policy.
                        if !seen.contains(&e) {
                            seen.push(e);
                        }
                    }
                    if stop_in.load(Ordering::Relaxed) {
                        return seen;
                    }
                    std::thread::sleep(std::time::Duration::from_millis(100));
                }
            })?;
        Ok(Self { stop, thread })
    }

    pub(crate) fn stop(self) -> Vec<String> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or_default()
    }
}

/// Waits up to `max_s` for no other process to have real-time threads; the last ones seen.
pub(crate) fn wait_for_quiet(max_s: f64) -> Vec<String> {
    let t0 = std::time::Instant::now();
    loop {
        let now = foreign_rt_threads();
        if now.is_empty() || t0.elapsed().as_secs_f64() >= max_s {
            return now;
        }
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
}

/// The 1-minute load average.
pub(crate) fn loadavg() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(f64::NAN)
}

/// User + system CPU time of this process, s (/proc/self/stat, clock ticks of 1/100 s: the
/// USER_HZ of every Linux ABI in use).
pub(crate) fn process_cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the command name, which is in parentheses and may hold spaces.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the whole line, 12 and 13 after ')'.
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok());
    match (tick(11), tick(12)) {
        (Some(u), Some(s)) => (u + s) / 100.0,
        _ => f64::NAN,
    }
}
