//! Host noise over a run: the CPU time the hypervisor stole (`/proc/stat`) and the involuntary
//! context switches of each process (`/proc/<pid>/status`, or `wait4`'s rusage once reaped),
//! so that a bad tail can be told apart from a bad loop; and the machine and scheduling a run
//! records in `run.json`.

use asv_run_folder::run_json::{Machine, Scheduling};

/// The machine's CPU time so far, in clock ticks (`USER_HZ`), summed over all CPUs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CpuTimes {
    /// Every state: user, nice, system, idle, iowait, irq, softirq, steal.
    pub total: u64,
    /// Time a virtual CPU was runnable but the hypervisor ran something else.
    pub steal: u64,
}

impl CpuTimes {
    /// Now, from `/proc/stat`; `None` where it cannot be read.
    pub fn now() -> Option<Self> {
        parse_proc_stat(&std::fs::read_to_string("/proc/stat").ok()?)
    }

    /// The steal time between `self` (earlier) and `later`, as a percentage of all CPU time
    /// then (0 when no time passed).
    pub fn steal_percent_until(&self, later: &CpuTimes) -> f64 {
        let total = later.total.saturating_sub(self.total);
        let steal = later.steal.saturating_sub(self.steal);
        if total == 0 {
            0.0
        } else {
            100.0 * steal as f64 / total as f64
        }
    }
}

/// The aggregate `cpu` line of `/proc/stat`: `cpu user nice system idle iowait irq softirq
/// steal guest guest_nice` (guest time is already counted in user time, so it is left out).
pub fn parse_proc_stat(text: &str) -> Option<CpuTimes> {
    let line = text.lines().find(|l| l.starts_with("cpu "))?;
    let fields: Vec<u64> = line
        .split_whitespace()
        .skip(1)
        .take(8)
        .map(|f| f.parse().ok())
        .collect::<Option<_>>()?;
    if fields.len() < 8 {
        return None;
    }
    Some(CpuTimes {
        total: fields.iter().sum(),
        steal: fields[7],
    })
}

/// `nonvoluntary_ctxt_switches` of `/proc/<pid>/status`: how often the kernel took the CPU
/// from the process while it could still run.
pub fn parse_involuntary_switches(status: &str) -> Option<u64> {
    status
        .lines()
        .find_map(|l| l.strip_prefix("nonvoluntary_ctxt_switches:"))
        .and_then(|v| v.trim().parse().ok())
}

/// The involuntary context switches of a running process so far.
pub fn involuntary_switches(pid: i32) -> Option<u64> {
    parse_involuntary_switches(&std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?)
}

/// This process's involuntary context switches so far.
pub fn own_involuntary_switches() -> u64 {
    // SAFETY: rusage is plain data; getrusage only writes it.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: a valid pointer to a rusage.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } == 0 {
        usage.ru_nivcsw as u64
    } else {
        0
    }
}

/// User plus system CPU time from a `/proc/<pid>/stat` line, ns (fields 14 and 15, in clock
/// ticks; the command name in parentheses may hold spaces, so fields count from its `)`).
pub fn parse_cpu_ns(stat: &str) -> Option<u64> {
    let rest = &stat[stat.rfind(')')? + 1..];
    let mut fields = rest.split_whitespace().skip(11);
    let utime: u64 = fields.next()?.parse().ok()?;
    let stime: u64 = fields.next()?.parse().ok()?;
    Some((utime + stime) * (1_000_000_000 / clock_ticks_per_second()))
}

/// `USER_HZ`: the unit of `/proc`'s CPU times.
fn clock_ticks_per_second() -> u64 {
    // SAFETY: sysconf has no memory preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if hz > 0 {
        hz as u64
    } else {
        100
    }
}

/// The CPU time of a running process so far, ns.
pub fn cpu_ns(pid: i32) -> Option<u64> {
    parse_cpu_ns(&std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?)
}

/// User plus system time of a `rusage`, ns.
pub fn rusage_cpu_ns(u: &libc::rusage) -> u64 {
    let ns = |t: libc::timeval| t.tv_sec as u64 * 1_000_000_000 + t.tv_usec as u64 * 1_000;
    ns(u.ru_utime) + ns(u.ru_stime)
}

/// This process's CPU time so far, ns.
pub fn own_cpu_ns() -> u64 {
    // SAFETY: rusage is plain data; getrusage only writes it.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: a valid pointer to a rusage.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } == 0 {
        rusage_cpu_ns(&usage)
    } else {
        0
    }
}

/// The name of a policy number of `sched_getscheduler` (`SCHED_RESET_ON_FORK` masked).
pub fn policy_name(policy: i32) -> String {
    match policy & !libc::SCHED_RESET_ON_FORK {
        libc::SCHED_OTHER => "SCHED_OTHER".into(),
        libc::SCHED_FIFO => "SCHED_FIFO".into(),
        libc::SCHED_RR => "SCHED_RR".into(),
        libc::SCHED_BATCH => "SCHED_BATCH".into(),
        libc::SCHED_IDLE => "SCHED_IDLE".into(),
        6 => "SCHED_DEADLINE".into(),
        other => format!("policy {other}"),
    }
}

/// The scheduling of process `pid` (0: this one); `None` once it is gone.
pub fn scheduling_of(pid: i32) -> Option<Scheduling> {
    // SAFETY: no memory is passed.
    let policy = unsafe { libc::sched_getscheduler(pid) };
    if policy < 0 {
        return None;
    }
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: a valid pointer to a sched_param.
    if unsafe { libc::sched_getparam(pid, &mut param) } != 0 {
        return None;
    }
    Some(Scheduling {
        policy: policy_name(policy),
        priority: param.sched_priority,
    })
}

/// This machine.
pub fn this_machine() -> Machine {
    // SAFETY: utsname is plain data; uname only writes it.
    let mut uts: libc::utsname = unsafe { std::mem::zeroed() };
    // SAFETY: a valid pointer to a utsname.
    let ok = unsafe { libc::uname(&mut uts) } == 0;
    let text = |field: &[libc::c_char]| -> String {
        let bytes: Vec<u8> = field
            .iter()
            .take_while(|&&c| c != 0)
            .map(|&c| c as u8)
            .collect();
        String::from_utf8_lossy(&bytes).into_owned()
    };
    let (name, kernel) = match ok {
        true => (text(&uts.nodename), text(&uts.release)),
        false => Default::default(),
    };
    Machine {
        name,
        kernel,
        cpu_model: std::fs::read_to_string("/proc/cpuinfo")
            .map(|c| parse_cpu_model(&c))
            .unwrap_or_default(),
        cpus: std::thread::available_parallelism().map_or(0, |n| n.get()),
    }
}

/// The first `model name` of `/proc/cpuinfo` (x86; other architectures may have none).
pub fn parse_cpu_model(cpuinfo: &str) -> String {
    cpuinfo
        .lines()
        .find_map(|l| {
            let (key, value) = l.split_once(':')?;
            (key.trim() == "model name").then(|| value.trim().to_string())
        })
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proc_stat_gives_total_and_steal() {
        let text = "cpu  100 5 50 800 10 1 2 32 7 0\ncpu0 50 2 25 400 5 0 1 16 3 0\nintr 1\n";
        let t = parse_proc_stat(text).expect("parses");
        assert_eq!(
            t,
            CpuTimes {
                total: 1000,
                steal: 32
            }
        );
        let later = CpuTimes {
            total: 2000,
            steal: 132,
        };
        assert_eq!(t.steal_percent_until(&later), 10.0);
        assert_eq!(t.steal_percent_until(&t), 0.0);
        assert_eq!(
            parse_proc_stat("cpu  1 2 3\n"),
            None,
            "a kernel without steal"
        );
        assert_eq!(parse_proc_stat("intr 1\n"), None);
    }

    #[test]
    fn stat_gives_user_plus_system_time() {
        let hz = clock_ticks_per_second();
        // Field 14 (utime) 250, field 15 (stime) 50 clock ticks; a name with a `) (` in it.
        let stat = "42 (asv) (x) S 1 42 42 0 -1 4194560 100 0 0 0 250 50 0 0 20 0 1 0 5 0 0\n";
        assert_eq!(parse_cpu_ns(stat), Some(300 * 1_000_000_000 / hz));
        assert_eq!(parse_cpu_ns("42 (asv) S 1"), None);
        assert!(cpu_ns(std::process::id() as i32).is_some());
    }

    #[test]
    fn status_gives_the_involuntary_switches() {
        let status =
            "Name:\tasv-plant\nvoluntary_ctxt_switches:\t1200\nnonvoluntary_ctxt_switches:\t37\n";
        assert_eq!(parse_involuntary_switches(status), Some(37));
        assert_eq!(parse_involuntary_switches("Name:\tx\n"), None);
        let me = std::process::id() as i32;
        assert!(
            involuntary_switches(me).is_some(),
            "this process has a status"
        );
        assert!(CpuTimes::now().is_some_and(|t| t.total > 0 && t.steal <= t.total));
    }

    #[test]
    fn cpuinfo_gives_the_first_model_name() {
        let info = "processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel\t\t: 1\nmodel name\t: AMD EPYC 7R13 Processor\n\nprocessor\t: 1\nmodel name\t: other\n";
        assert_eq!(parse_cpu_model(info), "AMD EPYC 7R13 Processor");
        assert_eq!(
            parse_cpu_model("processor : 0\nmodel : 1\n"),
            "",
            "arm has none"
        );
    }

    #[test]
    fn this_process_runs_under_a_named_policy() {
        let s = scheduling_of(0).expect("this process has a policy");
        assert!(s.policy.starts_with("SCHED_"), "{s:?}");
        assert_eq!(
            policy_name(libc::SCHED_FIFO | libc::SCHED_RESET_ON_FORK),
            "SCHED_FIFO"
        );
        assert_eq!(scheduling_of(i32::MAX), None, "no such process");
        let m = this_machine();
        assert!(!m.kernel.is_empty() && m.cpus > 0, "{m:?}");
    }
}
