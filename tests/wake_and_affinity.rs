//! `--cpu` and `--controller-wait` with real processes: refusals name the flag and exit 2;
//! a pinned run puts each process (a swapped-in and a restarted controller too) on the CPU
//! it was given, as every process reports it from the kernel's own reading of its affinity;
//! realtime runs with each controller wait complete and record every process's CPU time.

mod support;

use std::process::Output;

use support::{repo, timing};

/// `asv run …` from the repository root with `RUST_LOG`, stderr captured.
fn run(args: &[&str], rust_log: Option<&str>) -> Output {
    run_with(args, rust_log, None)
}

/// [`run`], the first controller failing as `fault` says.
fn run_with(args: &[&str], rust_log: Option<&str>, fault: Option<&str>) -> Output {
    let mut c = support::asv_command();
    if let Some(f) = fault {
        support::inject(&mut c, f);
    }
    c.arg("run").args(args).current_dir(repo());
    match rust_log {
        Some(l) => c.env("RUST_LOG", l),
        None => c.env_remove("RUST_LOG"),
    };
    c.stdin(std::process::Stdio::null())
        .output()
        .expect("asv run starts")
}

fn assert_refused(o: &Output, message: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err, format!("error: {message}\n"));
    assert!(o.stdout.is_empty());
}

#[test]
fn cpu_refusals_name_the_flag_and_exit_2() {
    let allowed = asv_node::process::allowed_cpus().expect("this process's CPUs");
    let list = allowed
        .iter()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let beyond = allowed.last().expect("at least one CPU") + 1;
    let cases = [
        (
            "vessel=0".to_string(),
            "--cpu: unknown role `vessel` (plant, controller, reference or supervisor)".to_string(),
        ),
        (
            "plant=0,plant=0".into(),
            "--cpu: plant is given twice".into(),
        ),
        (
            "plant:0".into(),
            "--cpu: `plant:0`: expected ROLE=CPU, e.g. plant=0,controller=1".into(),
        ),
        (
            "controller=-1".into(),
            "--cpu: `controller=-1`: expected ROLE=CPU, e.g. plant=0,controller=1".into(),
        ),
        (
            format!("controller={beyond}"),
            format!("--cpu: CPU {beyond} is not one this process may run on (allowed: {list})"),
        ),
    ];
    for (value, message) in cases {
        let o = run(
            &["config/circular.toml", "--lockstep", "-q", "--cpu", &value],
            None,
        );
        assert_refused(&o, &message);
    }
}

#[test]
fn a_pinned_run_puts_every_process_and_every_controller_on_its_cpu() {
    let allowed = asv_node::process::allowed_cpus().expect("this process's CPUs");
    let (plant, controller) = (allowed[0], *allowed.last().expect("at least one CPU"));
    let pins = format!("plant={plant},controller={controller}");
    // A swap brings a second controller at 3 s (tick 300); a crash of epoch 1 at tick 200
    // brings its replacement.
    for (extra, fault, swaps, restarts) in [
        (&["--swap-at", "3=fuzzy-pid"][..], None, 1, 0),
        (&[][..], Some("crash-at=200"), 0, 1),
    ] {
        let out = tempfile::tempdir().expect("temp dir");
        let mut args = vec!["config/circular.toml", "--lockstep", "--duration", "10"];
        args.extend(extra);
        args.extend(["--cpu", &pins, "-q", "--out"]);
        args.push(out.path().to_str().expect("utf-8 path"));
        let o = run_with(&args, Some("warn,asv_node=info"), fault);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{extra:?} {fault:?}: {err}");
        let count = |needle: &str| err.lines().filter(|l| l.contains(needle)).count();
        assert_eq!(
            count(&format!("plant: pinned to CPUs [{plant}]")),
            1,
            "{err}"
        );
        assert_eq!(
            count(&format!("controller: pinned to CPUs [{controller}]")),
            2,
            "epoch 1 and the one after it: {err}"
        );
        assert_eq!(count("reference: pinned"), 0, "not asked for: {err}");
        let t = timing(out.path());
        assert_eq!(t["ticks"], 1000);
        assert_eq!(t["swaps"].as_array().expect("swaps").len(), swaps, "{t}");
        assert_eq!(
            t["restarts"].as_array().expect("restarts").len(),
            restarts,
            "{t}"
        );
    }
}

#[test]
fn realtime_runs_complete_with_every_controller_wait_and_record_cpu_time() {
    for wait in ["block", "poll", "hybrid"] {
        let out = tempfile::tempdir().expect("temp dir");
        let o = run(
            &[
                "config/circular.toml",
                "--duration",
                "0.5",
                "--controller-wait",
                wait,
                "-q",
                "--out",
                out.path().to_str().expect("utf-8 path"),
            ],
            None,
        );
        assert!(
            o.status.success(),
            "{wait}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let t = timing(out.path());
        assert_eq!(t["ticks"], 50, "{wait}");
        assert_eq!(t["lost_samples"], 0, "{wait}");
        for role in ["plant", "controller", "reference", "supervisor"] {
            let cpu = t["cpu_percent"][role].as_f64().expect("a number");
            // Every process that ran used some CPU: the field is filled for each.
            assert!(cpu > 0.0, "{wait} {role}: {cpu} % in {t}");
        }
    }
}
