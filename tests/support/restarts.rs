//! Ten SIGKILLs of a run's controller: the restarts they give, and the jump at each change
//! of instance beside the largest per-tick change of the 100 ticks before it.

use std::path::Path;
use std::time::Duration;

use super::{children_of, kill, largest_jump, read_log, run_files, timing, wait_for_controller};
use super::{KillOnDrop, Log, Running};

/// One restart as the log shows it: `(tick, from, to, jump, largest change before)`.
pub type Change = (usize, String, String, f64, f64);

/// The jump at each change of controller instance in `log` (a restart or a swap) beside the
/// largest per-tick change of the 100 ticks before it.
pub fn instance_changes(log: &Log) -> Vec<Change> {
    (1..log.rows.len())
        .filter(|&k| log.rows[k].controller != log.rows[k - 1].controller)
        .map(|k| {
            (
                k,
                log.rows[k - 1].controller.clone(),
                log.rows[k].controller.clone(),
                largest_jump(log, k, k + 1),
                largest_jump(log, k.saturating_sub(100), k),
            )
        })
        .collect()
}

/// The newest process of controller epoch `epoch` among `sup`'s children whose command line
/// holds `program`.
pub fn controller_process(sup: u32, program: &str, epoch: u32) -> Option<u32> {
    children_of(sup)
        .into_iter()
        .find(|(_, c)| c.contains(program) && c.contains(&format!("--epoch {epoch} ")))
        .map(|(p, _)| p)
}

/// Kills the controller of `run` (its process's command line holds `program`, its law is
/// `law`) ten times, each 0.3–1.3 s after the instance became active, then ends the run with
/// SIGINT. Checks: ten restarts, no lost sample, nothing left of the run; the ten changes of
/// instance (printed as a table), each no larger than the largest per-tick change of the 100
/// ticks before it.
pub fn ten_sigkills(mut run: Running, out: &Path, program: &str, law: &str) -> Vec<Change> {
    let (sup, prefix) = (run.sup, run.prefix.clone());
    let mut seed = 0x2545_f491_4f6c_dd1d_u64 ^ u64::from(std::process::id());
    // On a failure, end the run and show what the supervisor said.
    let fail = |guard: &mut KillOnDrop, what: String| -> ! {
        kill(sup, libc::SIGINT);
        let o = guard
            .0
            .take()
            .expect("child")
            .wait_with_output()
            .expect("run ends");
        panic!("{what}\n{}", String::from_utf8_lossy(&o.stderr));
    };
    for n in 1..=10u32 {
        if !wait_for_controller(&prefix, &format!("{law}#{n}"), Duration::from_secs(30)) {
            fail(&mut run.guard, format!("{law}#{n} never became active"));
        }
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        std::thread::sleep(Duration::from_millis(300 + seed % 1000));
        let pid = controller_process(sup, program, n)
            .unwrap_or_else(|| fail(&mut run.guard, format!("no {law}#{n} process")));
        kill(pid, libc::SIGKILL);
    }
    if !wait_for_controller(&prefix, &format!("{law}#11"), Duration::from_secs(30)) {
        fail(&mut run.guard, format!("{law}#11 never became active"));
    }
    // End the run early: SIGINT writes the partial log.
    kill(sup, libc::SIGINT);
    let o = run.finish();
    let stderr = String::from_utf8_lossy(&o.stderr);
    let t = timing(out);
    assert_eq!(t["lost_samples"], 0, "{t}");
    let restarts = t["restarts"].as_array().expect("restarts");
    assert_eq!(restarts.len(), 10, "{t}\n{stderr}");
    let changes = instance_changes(&read_log(&out.join("log.csv")));
    eprintln!("restart tick, from → to, jump, largest change of the 100 ticks before:");
    for (k, from, to, jump, largest) in &changes {
        eprintln!("{k:>6}  {from} → {to}  {jump:.6}  {largest:.6}");
    }
    assert_eq!(changes.len(), 10, "{changes:?}");
    for (k, from, to, jump, largest) in &changes {
        assert!(
            jump <= &(largest + 1e-9),
            "{from} → {to} at tick {k}: jump {jump} over the largest change before, {largest}"
        );
    }
    assert!(run_files(&prefix).is_empty(), "{:?}", run_files(&prefix));
    changes
}
