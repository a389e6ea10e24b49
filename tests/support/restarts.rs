//! Restarts of a run's controller: ten SIGKILLs in a realtime run (the restarts they give,
//! and the jump at each change of instance beside the largest per-tick change of the 100
//! ticks before it), and a crash at a fixed tick in lockstep, twice.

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

/// Two lockstep runs (`run` records one and returns its folder) whose controller crashes at
/// tick 150: the same bytes, one restart, `ticks` rows, and the restarted instance
/// `restarted` commands from the crash tick (lockstep waits for it) with the held command,
/// to the bit, then moves on (it is a real controller again). Returns the first run's folder.
pub fn crash_at_150_twice(
    run: impl Fn() -> tempfile::TempDir,
    ticks: usize,
    restarted: &str,
) -> tempfile::TempDir {
    let (a, b) = (run(), run());
    let bytes = |d: &tempfile::TempDir| std::fs::read(d.path().join("log.csv")).expect("log.csv");
    assert!(
        bytes(&a) == bytes(&b),
        "two lockstep runs with the same crash differ"
    );
    let t = timing(a.path());
    assert_eq!(t["restarts"].as_array().expect("restarts").len(), 1, "{t}");
    let log = read_log(&a.path().join("log.csv"));
    assert_eq!(log.rows.len(), ticks);
    let k = log
        .rows
        .iter()
        .position(|r| r.controller == restarted)
        .expect("the restarted instance commands");
    assert_eq!(
        k, 150,
        "lockstep waits for the restarted instance at the crash tick"
    );
    for c in ["tau_x", "tau_y", "tau_psi"] {
        assert_eq!(
            log.rows[k].get(c).to_bits(),
            log.rows[k - 1].get(c).to_bits(),
            "{c}: first command after the restart is the held one"
        );
    }
    assert_ne!(log.rows[k + 5].get("tau_x"), log.rows[k].get("tau_x"));
    a
}
