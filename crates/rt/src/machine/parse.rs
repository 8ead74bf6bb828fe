//! Pure parsers over the text of /proc and /sys files: each takes the file's contents and
//! returns plain data, so every one is tested on hand-made inputs.

use serde::{Deserialize, Serialize};

/// A kernel CPU list ("0-3,5", "1", "") as CPU numbers, ascending. Tokens that are not
/// numbers or ranges (isolcpus flags such as `nohz`, `domain`) are skipped.
pub fn cpu_list(text: &str) -> Vec<usize> {
    let mut v = Vec::new();
    for tok in text.trim().split(',') {
        let tok = tok.trim();
        // "0-7:2/4" (group syntax) is rare; take the range part before ':'.
        let range = tok.split(':').next().unwrap_or("");
        match range.split_once('-') {
            Some((a, b)) => {
                if let (Ok(a), Ok(b)) = (a.parse::<usize>(), b.parse::<usize>()) {
                    v.extend(a..=b.min(a + 4096));
                }
            }
            None => {
                if let Ok(c) = range.parse() {
                    v.push(c);
                }
            }
        }
    }
    v.sort_unstable();
    v.dedup();
    v
}

/// CPU numbers in the kernel's list form ("0-2,5"), what the affinity files accept.
pub fn format_cpu_list(cpus: &[usize]) -> String {
    let mut c: Vec<usize> = cpus.to_vec();
    c.sort_unstable();
    c.dedup();
    let mut parts = Vec::new();
    let mut i = 0;
    while i < c.len() {
        let start = c[i];
        while i + 1 < c.len() && c[i + 1] == c[i] + 1 {
            i += 1;
        }
        parts.push(if c[i] == start {
            start.to_string()
        } else {
            format!("{start}-{}", c[i])
        });
        i += 1;
    }
    parts.join(",")
}

/// The value of `key=` on the kernel command line (/proc/cmdline); None when absent.
pub fn cmdline_param<'a>(cmdline: &'a str, key: &str) -> Option<&'a str> {
    cmdline
        .split_whitespace()
        // Arguments after "--" go to init, not the kernel.
        .take_while(|w| *w != "--")
        .find_map(|w| w.strip_prefix(key)?.strip_prefix('='))
}

/// The CPUs a CPU-list parameter names (`isolcpus=nohz,domain,1-3` gives 1, 2, 3).
pub fn cmdline_cpus(cmdline: &str, key: &str) -> Vec<usize> {
    cmdline_param(cmdline, key)
        .map(cpu_list)
        .unwrap_or_default()
}

/// One row of /proc/interrupts that fired on a CPU.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct IrqCount {
    /// The IRQ number, or the per-CPU name (LOC, RES, CAL, TLB ...).
    pub irq: String,
    /// Interrupts taken on the CPU since boot.
    pub count: u64,
    /// The device or description column.
    pub name: String,
}

impl IrqCount {
    /// A numbered IRQ (has /proc/irq/N/smp_affinity, may be movable); per-CPU ones never are.
    pub fn is_numbered(&self) -> bool {
        self.irq.chars().all(|c| c.is_ascii_digit())
    }
}

/// The rows of /proc/interrupts with a non-zero count on `cpu`.
pub fn interrupts_on_cpu(text: &str, cpu: usize) -> Vec<IrqCount> {
    let mut lines = text.lines();
    let Some(header) = lines.next() else {
        return Vec::new();
    };
    let want = format!("CPU{cpu}");
    let Some(col) = header.split_whitespace().position(|h| h == want) else {
        return Vec::new();
    };
    let ncpus = header.split_whitespace().count();
    lines
        .filter_map(|l| {
            let (irq, rest) = l.split_once(':')?;
            let fields: Vec<&str> = rest.split_whitespace().collect();
            let count: u64 = fields.get(col)?.parse().ok()?;
            let name = fields
                .iter()
                .skip(ncpus)
                .copied()
                .collect::<Vec<_>>()
                .join(" ");
            (count > 0).then(|| IrqCount {
                irq: irq.trim().to_string(),
                count,
                name,
            })
        })
        .collect()
}

/// One CPU's line of /proc/stat, in USER_HZ ticks (1/100 s on every Linux build).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct CpuTimes {
    pub user: u64,
    pub nice: u64,
    pub system: u64,
    pub idle: u64,
    pub iowait: u64,
    pub irq: u64,
    pub softirq: u64,
    /// Time the hypervisor ran something else while this vCPU wanted to run.
    pub steal: u64,
}

/// USER_HZ: the unit of /proc/stat, ticks per second (fixed at 100 by the kernel ABI).
pub const USER_HZ: u64 = 100;

/// The `cpuN` line of /proc/stat (`None` for the `cpu` total when `cpu` is None).
pub fn cpu_times(stat: &str, cpu: Option<usize>) -> Option<CpuTimes> {
    let key = match cpu {
        Some(c) => format!("cpu{c}"),
        None => "cpu".to_string(),
    };
    let line = stat
        .lines()
        .find(|l| l.split_whitespace().next() == Some(key.as_str()))?;
    let n: Vec<u64> = line
        .split_whitespace()
        .skip(1)
        .map(|x| x.parse().unwrap_or(0))
        .collect();
    let at = |i: usize| n.get(i).copied().unwrap_or(0);
    Some(CpuTimes {
        user: at(0),
        nice: at(1),
        system: at(2),
        idle: at(3),
        iowait: at(4),
        irq: at(5),
        softirq: at(6),
        steal: at(7),
    })
}

/// The effective capability mask (`CapEff:` of /proc/PID/status).
pub fn cap_eff(status: &str) -> Option<u64> {
    status.lines().find_map(|l| {
        let v = l.strip_prefix("CapEff:")?;
        u64::from_str_radix(v.trim(), 16).ok()
    })
}

/// Capability numbers (linux/capability.h).
pub const CAP_IPC_LOCK: u32 = 14;
pub const CAP_SYS_NICE: u32 = 23;

/// Whether the CPU flags of /proc/cpuinfo carry `hypervisor` (a virtual machine).
pub fn cpuinfo_hypervisor(cpuinfo: &str) -> bool {
    cpuinfo.lines().any(|l| {
        l.split_once(':').is_some_and(|(k, v)| {
            k.trim() == "flags" && v.split_whitespace().any(|f| f == "hypervisor")
        })
    })
}

/// /proc/PID/task/TID/schedstat: ns on the CPU, ns waiting on a run queue, time slices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SchedStat {
    pub run_ns: u64,
    pub wait_ns: u64,
    pub slices: u64,
}

pub fn schedstat(text: &str) -> Option<SchedStat> {
    let mut it = text.split_whitespace().map(|x| x.parse::<u64>().ok());
    Some(SchedStat {
        run_ns: it.next()??,
        wait_ns: it.next()??,
        slices: it.next().flatten().unwrap_or(0),
    })
}

/// What /proc/PID/task/TID/stat says of a thread's scheduling.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TaskSched {
    pub comm: String,
    /// The CPU it last ran on.
    pub processor: usize,
    /// 1..=99 for real-time policies, 0 otherwise.
    pub rt_priority: u32,
    /// 0 normal, 1 FIFO, 2 RR, 3 batch, 5 idle, 6 deadline.
    pub policy: u32,
    /// utime + stime, USER_HZ ticks.
    pub cpu_ticks: u64,
}

impl TaskSched {
    /// FIFO, RR or DEADLINE: a thread that can take a CPU from the sim thread's priority.
    pub fn is_realtime(&self) -> bool {
        matches!(self.policy, 1 | 2 | 6)
    }
}

/// Parses /proc/PID/task/TID/stat (comm may hold spaces and parentheses: the fields
/// start after the last ')').
pub fn task_stat(text: &str) -> Option<TaskSched> {
    let open = text.find('(')?;
    let close = text.rfind(')')?;
    let comm = text.get(open + 1..close)?.to_string();
    // Field 3 (state) is index 0 here; the man page numbers from 1.
    let f: Vec<&str> = text.get(close + 1..)?.split_whitespace().collect();
    let num = |field: usize| f.get(field - 3).and_then(|x| x.parse::<u64>().ok());
    Some(TaskSched {
        comm,
        processor: num(39)? as usize,
        rt_priority: num(40)? as u32,
        policy: num(41)? as u32,
        cpu_ticks: num(14)? + num(15)?,
    })
}

/// The bracketed choice of a sysfs multiple-choice file ("none voluntary (full) lazy" or
/// "[madvise] never"), or the whole text when nothing is bracketed.
pub fn current_choice(text: &str) -> String {
    for (open, close) in [('(', ')'), ('[', ']')] {
        if let Some(s) = text.find(open) {
            if let Some(e) = text[s..].find(close) {
                return text[s + 1..s + e].to_string();
            }
        }
    }
    text.trim().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_parse_and_format_both_ways() {
        assert_eq!(cpu_list("0-3,5"), vec![0, 1, 2, 3, 5]);
        assert_eq!(cpu_list("nohz,domain,1-2"), vec![1, 2]);
        assert_eq!(cpu_list(" 1\n"), vec![1]);
        assert!(cpu_list("").is_empty());
        assert!(cpu_list("(null)").is_empty());
        assert_eq!(format_cpu_list(&[5, 0, 1, 2]), "0-2,5");
        assert_eq!(format_cpu_list(&[1]), "1");
        assert_eq!(format_cpu_list(&[]), "");
        assert_eq!(cpu_list(&format_cpu_list(&[0, 2, 3, 7])), vec![0, 2, 3, 7]);
    }

    #[test]
    fn cmdline_parameters_stop_at_the_init_arguments() {
        let c = "quiet isolcpus=nohz,domain,1-3 nohz_full=1-3 rcu_nocbs=2 -- isolcpus=0";
        assert_eq!(cmdline_param(c, "nohz_full"), Some("1-3"));
        assert_eq!(cmdline_cpus(c, "isolcpus"), vec![1, 2, 3]);
        assert_eq!(cmdline_cpus(c, "rcu_nocbs"), vec![2]);
        assert_eq!(cmdline_param("quiet -- rcu_nocbs=1", "rcu_nocbs"), None);
        // A prefix of another key is not the key.
        assert_eq!(cmdline_param("nohz_full_x=1", "nohz_full"), None);
    }

    #[test]
    fn interrupts_are_read_from_the_cpus_column() {
        let t = "           CPU0       CPU1       \n\
                  24:          1          0  IO-APIC   5-edge      ACPI:Ged\n\
                  36:          0      35805 PCI-MSIX-0000:00:02.0   1-edge      virtio1-req.0\n\
                 LOC:     745658     767989   Local timer interrupts\n\
                 ERR:          0\n";
        let on1 = interrupts_on_cpu(t, 1);
        assert_eq!(on1.len(), 2, "{on1:?}");
        assert_eq!(on1[0].irq, "36");
        assert_eq!(on1[0].count, 35805);
        assert!(on1[0].name.ends_with("virtio1-req.0"), "{}", on1[0].name);
        assert!(on1[0].is_numbered() && !on1[1].is_numbered());
        assert_eq!(interrupts_on_cpu(t, 0)[0].irq, "24");
        assert!(interrupts_on_cpu(t, 7).is_empty());
        assert!(interrupts_on_cpu("", 0).is_empty());
    }

    #[test]
    fn stat_lines_give_each_cpu_its_times() {
        let s = "cpu  131124 0 19882 55334 426 0 144 1789 0 0\n\
                 cpu0 60000 0 9000 30000 200 0 70 800 0 0\n\
                 cpu1 71124 0 10882 25334 226 0 74 989 0 0\n\
                 intr 123\n";
        let c1 = cpu_times(s, Some(1)).unwrap();
        assert_eq!((c1.user, c1.softirq, c1.steal), (71124, 74, 989));
        assert_eq!(cpu_times(s, None).unwrap().steal, 1789);
        assert_eq!(cpu_times(s, Some(2)), None);
        // An old kernel without the steal column reads as zero steal.
        assert_eq!(cpu_times("cpu0 1 2 3 4\n", Some(0)).unwrap().steal, 0);
    }

    #[test]
    fn capabilities_hypervisor_and_schedstat() {
        let st = "Name:\tx\nCapEff:\t0000000000800000\n";
        let caps = cap_eff(st).unwrap();
        assert!(caps & (1 << CAP_SYS_NICE) != 0 && caps & (1 << CAP_IPC_LOCK) == 0);
        assert_eq!(cap_eff("Name: x\n"), None);
        assert!(cpuinfo_hypervisor(
            "flags\t\t: fpu vme hypervisor lahf_lm\n"
        ));
        assert!(!cpuinfo_hypervisor(
            "flags\t\t: fpu vme\nmodel name: hypervisor\n"
        ));
        assert_eq!(
            schedstat("123 456 7\n"),
            Some(SchedStat {
                run_ns: 123,
                wait_ns: 456,
                slices: 7
            })
        );
        assert_eq!(schedstat("x"), None);
    }

    #[test]
    fn task_stat_survives_odd_thread_names() {
        // 52 fields; comm with a space and a ')'. processor 1, rt_priority 99, policy 1.
        let mut fields: Vec<String> = (3..=52).map(|i| i.to_string()).collect();
        fields[0] = "S".into(); // state
        fields[14 - 3] = "7".into(); // utime
        fields[15 - 3] = "5".into(); // stime
        fields[39 - 3] = "1".into();
        fields[40 - 3] = "99".into();
        fields[41 - 3] = "1".into();
        let text = format!("17 (migration/1 x)) {}", fields.join(" "));
        let t = task_stat(&text).unwrap();
        assert_eq!(t.comm, "migration/1 x)");
        assert_eq!((t.processor, t.rt_priority, t.policy), (1, 99, 1));
        assert_eq!(t.cpu_ticks, 12);
        assert!(t.is_realtime());
        assert_eq!(task_stat("17 (short) S 1 2"), None);
    }

    #[test]
    fn the_current_choice_is_the_bracketed_one() {
        assert_eq!(current_choice("none voluntary (full) lazy"), "full");
        assert_eq!(current_choice("always [madvise] never"), "madvise");
        assert_eq!(current_choice("performance\n"), "performance");
    }
}
