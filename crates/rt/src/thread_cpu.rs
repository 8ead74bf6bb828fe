//! Each thread's share of a CPU over a run (timing.json `thread_cpu`): how much the bench's
//! own threads (link rx/tx, the writer, the watchdog, the built-in TCU, ...) take from a
//! machine that may also host a TCU. Two snapshots of `/proc/self/task/TID`, one when the
//! loop starts and one when it ends, taken on the sim thread outside its loop; per thread
//! the CPU time between them over the wall time between them.
//!
//! CPU time comes from `schedstat` (ns on the CPU, exact); where the kernel has no
//! schedstat, from `stat`'s utime + stime (clock ticks, 10 ms steps).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::machine::{parse, SysRoot};

/// Clock ticks per second of /proc/PID/stat's utime and stime (USER_HZ, 100 on Linux).
const USER_HZ: u64 = 100;

/// One thread's CPU time at one instant.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ThreadSample {
    pub tid: i64,
    /// The thread's name (`comm`, at most 15 bytes).
    pub name: String,
    pub cpu_ns: u64,
}

/// Every thread of the process at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct CpuSnapshot {
    at: std::time::Instant,
    /// `schedstat` or `stat`: where the CPU times came from.
    source: &'static str,
    threads: Vec<ThreadSample>,
}

impl CpuSnapshot {
    /// Reads `proc/self/task/*` under `root`. Threads whose files vanish while they are read
    /// (a thread ending) are left out.
    pub fn take(root: &SysRoot) -> Self {
        let at = std::time::Instant::now();
        let mut threads = Vec::new();
        let mut source = "schedstat";
        let tids = std::fs::read_dir(root.path("proc/self/task"))
            .into_iter()
            .flatten()
            .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<i64>().ok());
        for tid in tids {
            let dir = format!("proc/self/task/{tid}");
            let Some(name) = root.read(&format!("{dir}/comm")) else {
                continue;
            };
            let cpu_ns = match root
                .read(&format!("{dir}/schedstat"))
                .and_then(|s| parse::schedstat(&s))
            {
                Some(s) => s.run_ns,
                None => match root
                    .read(&format!("{dir}/stat"))
                    .and_then(|s| stat_cpu_ns(&s))
                {
                    Some(ns) => {
                        source = "stat";
                        ns
                    }
                    None => continue,
                },
            };
            threads.push(ThreadSample { tid, name, cpu_ns });
        }
        threads.sort_by_key(|t| t.tid);
        CpuSnapshot {
            at,
            source,
            threads,
        }
    }

    pub fn threads(&self) -> &[ThreadSample] {
        &self.threads
    }
}

/// utime + stime of a `/proc/PID/task/TID/stat` line, ns. The name in parentheses may
/// hold spaces, so the fields are counted from the last `)`: utime and stime are fields 14
/// and 15 of the line, the 12th and 13th after the name.
pub fn stat_cpu_ns(line: &str) -> Option<u64> {
    let rest = &line[line.rfind(')')? + 1..];
    let mut it = rest.split_whitespace().skip(11);
    let utime: u64 = it.next()?.parse().ok()?;
    let stime: u64 = it.next()?.parse().ok()?;
    Some((utime + stime) * (1_000_000_000 / USER_HZ))
}

/// One thread's CPU over the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThreadCpu {
    pub name: String,
    pub tid: i64,
    /// CPU time between the two snapshots, ms.
    pub cpu_ms: f64,
    /// `cpu_ms` over the wall time between them: 1.0 = one whole CPU.
    pub share: f64,
}

/// timing.json `thread_cpu`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ThreadCpuReport {
    /// Wall time between the snapshots (the tick loop's run), s.
    pub wall_s: f64,
    /// `schedstat` (ns), `stat` (10 ms ticks) or empty (not measured).
    pub source: String,
    /// Every thread alive at the end, the largest share first (a thread started during the
    /// run counts from 0).
    pub threads: Vec<ThreadCpu>,
    /// The sim thread's share.
    pub sim_share: f64,
    /// Every other thread's together: what the bench takes besides its tick loop.
    pub helpers_share: f64,
    /// The largest share of one helper thread, and its name.
    pub busiest_helper: Option<ThreadCpu>,
}

impl ThreadCpuReport {
    /// The CPU each thread used from `start` to `end`; `sim_tid` is the sim thread.
    pub fn between(start: &CpuSnapshot, end: &CpuSnapshot, sim_tid: i64) -> Self {
        let wall_ns = end.at.saturating_duration_since(start.at).as_nanos() as f64;
        let before: BTreeMap<i64, u64> = start.threads.iter().map(|t| (t.tid, t.cpu_ns)).collect();
        let share = |ns: u64| {
            if wall_ns > 0.0 {
                ns as f64 / wall_ns
            } else {
                0.0
            }
        };
        let mut threads: Vec<ThreadCpu> = end
            .threads
            .iter()
            .map(|t| {
                let ns = t
                    .cpu_ns
                    .saturating_sub(before.get(&t.tid).copied().unwrap_or(0));
                ThreadCpu {
                    name: t.name.clone(),
                    tid: t.tid,
                    cpu_ms: ns as f64 / 1e6,
                    share: share(ns),
                }
            })
            .collect();
        threads.sort_by(|a, b| b.share.total_cmp(&a.share).then(a.tid.cmp(&b.tid)));
        let (sim, helpers): (Vec<&ThreadCpu>, Vec<&ThreadCpu>) =
            threads.iter().partition(|t| t.tid == sim_tid);
        ThreadCpuReport {
            wall_s: wall_ns / 1e9,
            source: end.source.to_string(),
            sim_share: sim.iter().map(|t| t.share).sum(),
            helpers_share: helpers.iter().map(|t| t.share).sum(),
            busiest_helper: helpers.first().map(|t| (*t).clone()),
            threads,
        }
    }

    /// "CPU: sim thread 25.7 %, helper threads 18.1 % (busiest bench-can-tx 6.6 %)" of one CPU.
    pub fn summary_line(&self) -> String {
        let busiest = self
            .busiest_helper
            .as_ref()
            .map(|t| format!(" (busiest {} {:.1} %)", t.name, t.share * 100.0))
            .unwrap_or_default();
        format!(
            "CPU: sim thread {:.1} %, helper threads {:.1} %{busiest} of one CPU",
            self.sim_share * 100.0,
            self.helpers_share * 100.0
        )
    }

    /// One line per thread, `name (tid): share % (cpu ms)`, the largest first.
    pub fn table(&self) -> String {
        let mut s = format!(
            "thread CPU over {:.1} s ({}): sim {:.1} %, helpers {:.1} %\n",
            self.wall_s,
            self.source,
            self.sim_share * 100.0,
            self.helpers_share * 100.0
        );
        for t in &self.threads {
            s.push_str(&format!(
                "  {:<16} {:>7} {:>7.2} % {:>10.1} ms\n",
                t.name,
                t.tid,
                t.share * 100.0,
                t.cpu_ms
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fake_task(
        root: &std::path::Path,
        tid: i64,
        name: &str,
        schedstat: Option<&str>,
        stat: &str,
    ) {
        let d = root.join(format!("proc/self/task/{tid}"));
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("comm"), format!("{name}\n")).unwrap();
        if let Some(s) = schedstat {
            std::fs::write(d.join("schedstat"), s).unwrap();
        }
        std::fs::write(d.join("stat"), stat).unwrap();
    }

    #[test]
    fn utime_and_stime_are_read_after_a_name_with_spaces_and_parentheses() {
        let line = "4242 (can tx (x)) S 1 2 3 4 5 6 7 8 9 10 250 31 0 0 20 0 1 0";
        assert_eq!(stat_cpu_ns(line), Some((250 + 31) * 10_000_000));
        assert_eq!(stat_cpu_ns("garbage"), None);
    }

    #[test]
    fn shares_are_the_cpu_between_two_snapshots_per_thread() {
        let dir = std::env::temp_dir().join(format!("dct-thread-cpu-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let root = SysRoot::at(&dir);
        let stat = "1 (x) S 1 2 3 4 5 6 7 8 9 10 0 0 0 0";
        fake_task(&dir, 10, "dct-sim", Some("1000000 0 1\n"), stat);
        fake_task(&dir, 11, "can-tx", Some("0 0 1\n"), stat);
        let start = CpuSnapshot::take(&root);
        assert_eq!(start.threads().len(), 2);
        fake_task(&dir, 10, "dct-sim", Some("9000000 0 1\n"), stat);
        fake_task(&dir, 11, "can-tx", Some("2000000 0 1\n"), stat);
        // A thread started during the run, on a kernel without schedstat: 3 ticks = 30 ms.
        fake_task(
            &dir,
            12,
            "dct-writer",
            None,
            "12 (dct-writer) S 1 2 3 4 5 6 7 8 9 10 2 1 0",
        );
        let end = CpuSnapshot::take(&root);
        let r = ThreadCpuReport::between(&start, &end, 10);
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(r.source, "stat");
        let by = |n: &str| r.threads.iter().find(|t| t.name == n).unwrap().clone();
        assert_eq!(by("dct-sim").cpu_ms, 8.0);
        assert_eq!(by("can-tx").cpu_ms, 2.0);
        assert_eq!(by("dct-writer").cpu_ms, 30.0);
        assert_eq!(r.threads[0].name, "dct-writer", "the largest share first");
        assert_eq!(r.busiest_helper.as_ref().unwrap().name, "dct-writer");
        let wall_ms = r.wall_s * 1e3;
        assert!(wall_ms > 0.0);
        assert!((r.helpers_share - 32.0 / wall_ms).abs() < 1e-9 * r.helpers_share.max(1.0));
        assert!((r.sim_share - 8.0 / wall_ms).abs() < 1e-9 * r.sim_share.max(1.0));
        assert!(r.table().contains("can-tx"));
        assert!(
            r.summary_line().contains("busiest dct-writer"),
            "{}",
            r.summary_line()
        );
    }

    #[test]
    fn the_real_process_shows_this_thread() {
        let snap = CpuSnapshot::take(&SysRoot::system());
        let me = crate::sys::thread_id();
        assert!(
            snap.threads().iter().any(|t| t.tid == me),
            "{:?}",
            snap.threads()
        );
    }
}
