//! End-to-end tests of the iceoryx2 layer: two `Session`s (two nodes) in one process, each
//! test under its own random prefix so tests (and concurrent `cargo test` runs) never meet.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use asv_ipc::samples::*;
use asv_ipc::spec::{self, ServiceSpec};
use asv_ipc::*;

/// Removes a run's files when dropped, also when the test panics.
struct Cleanup(String);

impl Drop for Cleanup {
    fn drop(&mut self) {
        let _ = remove_prefix_files(&self.0);
    }
}

/// Opens plant-side and controller-side sessions of a fresh run; removes its files on drop.
struct Run {
    prefix: String,
    a: Option<Session>,
    b: Option<Session>,
}

impl Run {
    fn new() -> Self {
        let prefix = unique_prefix("asvtest");
        let a = Session::open(&prefix, "a").expect("open a");
        let b = Session::open(&prefix, "b").expect("open b");
        Run {
            prefix,
            a: Some(a),
            b: Some(b),
        }
    }
    fn a(&self) -> &Session {
        self.a.as_ref().expect("a open")
    }
    fn b(&self) -> &Session {
        self.b.as_ref().expect("b open")
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        self.a.take();
        self.b.take();
        let _ = remove_prefix_files(&self.prefix);
    }
}

fn roundtrip<T: Topic + PartialEq>(run: &Run, value: T) {
    let tx = run.a().sender::<T>().expect("sender");
    let rx = run.b().receiver::<T>().expect("receiver");
    assert_eq!(rx.try_recv().expect("try_recv"), None);
    tx.send(value).expect("send");
    let got = rx
        .recv_blocking(Duration::from_secs(1))
        .expect("recv")
        .expect("a sample within 1 s");
    assert_eq!(got, value);
    assert_eq!(rx.try_recv().expect("try_recv"), None);
}

/// A hand-over block of `layout` holding `bytes`.
fn block(layout: &[u8; 4], bytes: &[u8]) -> HandoverState {
    let mut h = HandoverState {
        layout: u32::from_le_bytes(*layout),
        version: 1,
        len: bytes.len() as u32,
        ..Default::default()
    };
    h.bytes[..bytes.len()].copy_from_slice(bytes);
    h
}

#[test]
fn every_sample_type_round_trips() {
    let run = Run::new();
    roundtrip(
        &run,
        StateSample {
            k: 7,
            eta: [1.0, -2.0, 0.5],
            nu: [0.25, 0.0, -0.125],
            t_wake_ns: 11,
            t_publish_ns: 12,
            flags: StateSample::FLAG_FINAL,
            active_epoch: 3,
        },
    );
    roundtrip(
        &run,
        ReferenceSample {
            k: 8,
            eta_ref: [1.0, 2.0, 3.0],
            eta_ref_dot: [4.0, 5.0, 6.0],
            eta_ref_ddot: [7.0, 8.0, 9.0],
            t_publish_ns: 13,
        },
    );
    roundtrip(
        &run,
        CommandSample {
            k: 9,
            epoch: 2,
            _pad: 0,
            name: asv_ipc::samples::ControllerName::new("fuzzy-pid").expect("a valid name"),
            tau: [1.5, -1.5, 0.1],
            gains: [1., 2., 3., 4., 5., 6., 7., 8., 9.],
            handover: block(b"pid ", &[1, 2, 3, 4, 5]),
            t_receive_ns: 14,
            t_publish_ns: 15,
        },
    );
    roundtrip(
        &run,
        AppliedSample {
            k: 10,
            epoch: 2,
            status: AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS,
            tau: [0.0, 1.0, 2.0],
            t_wake_ns: 16,
            t_state_publish_ns: 17,
            t_command_ns: 18,
            source_k: 9,
            handover: block(b"fl  ", &[0xff; HandoverState::CAPACITY]),
        },
    );
    roundtrip(&run, ControlSample::activate_epoch(3, 1234));
    roundtrip(
        &run,
        ReadySample {
            process: ReadySample::CONTROLLER,
            epoch: 3,
            pid: std::process::id(),
            name: asv_ipc::samples::ControllerName::new("pid").expect("a valid name"),
            _pad: 0,
            t_join_ns: 1,
            t_node_ns: 2,
            t_ports_ns: 3,
        },
    );
}

#[test]
fn no_sample_lost_over_10000_sends_when_drained_in_batches() {
    let run = Run::new();
    let tx = run.a().sender::<StateSample>().expect("sender");
    let rx = run
        .b()
        .receiver_with_buffer::<StateSample>(RECORDER_BUFFER)
        .expect("receiver");
    assert_eq!(rx.buffer_size(), RECORDER_BUFFER);
    let mut next = 0u64;
    let mut check = |s: StateSample| {
        assert_eq!(s.k, next, "gap or reordering");
        next += 1;
    };
    for k in 0..10_000u64 {
        tx.send(StateSample {
            k,
            ..Default::default()
        })
        .expect("send");
        if k % 3000 == 2999 {
            rx.drain(&mut check).expect("drain");
        }
    }
    rx.drain(&mut check).expect("drain");
    assert_eq!(next, 10_000);
}

#[test]
fn a_full_buffer_overwrites_the_oldest_and_the_gap_is_visible_in_k() {
    let run = Run::new();
    let tx = run.a().sender::<StateSample>().expect("sender");
    let rx = run
        .b()
        .receiver_with_buffer::<StateSample>(16)
        .expect("receiver");
    for k in 0..100u64 {
        tx.send_without_notify(StateSample {
            k,
            ..Default::default()
        })
        .expect("publishers never block");
    }
    tx.notify().expect("notify");
    let mut ks = Vec::new();
    rx.drain(&mut |s| ks.push(s.k)).expect("drain");
    assert_eq!(ks, (84..100).collect::<Vec<_>>());
}

#[test]
fn spin_then_block_times_out_with_none() {
    let run = Run::new();
    let _tx = run.a().sender::<CommandSample>().expect("sender");
    let rx = run.b().receiver::<CommandSample>().expect("receiver");
    let t = Instant::now();
    let got = rx
        .recv_spin_then_block(Duration::from_micros(200), Duration::from_millis(20))
        .expect("recv");
    let took = t.elapsed();
    assert!(got.is_none());
    assert!(
        took >= Duration::from_millis(20),
        "returned early: {took:?}"
    );
    assert!(took < Duration::from_millis(500), "overslept: {took:?}");
    // a pure spin that outlives the timeout also ends
    let got = rx
        .recv_spin_then_block(Duration::from_secs(5), Duration::from_millis(2))
        .expect("recv");
    assert!(got.is_none());
    // deadline in the past: immediate
    assert!(rx.recv_until_ns(0).expect("recv").is_none());
    assert!(rx.recv_blocking(Duration::ZERO).expect("recv").is_none());
}

#[test]
fn blocking_wait_wakes_precisely_on_deadlines() {
    // The deadline wait must be much finer than iceoryx2's SO_RCVTIMEO-based timed_wait,
    // which the kernel rounds to scheduler ticks (several ms here). The median is used so
    // that preemption by concurrently running tests does not make this flaky.
    let run = Run::new();
    let rx = run.b().receiver::<CommandSample>().expect("receiver");
    let mut late: Vec<u64> = (0..21)
        .map(|_| {
            let deadline = monotonic_ns() + 1_000_000;
            assert!(rx.recv_until_ns(deadline).expect("recv").is_none());
            monotonic_ns().saturating_sub(deadline)
        })
        .collect();
    late.sort_unstable();
    let median = Duration::from_nanos(late[late.len() / 2]);
    assert!(
        median < Duration::from_millis(2),
        "woke {median:?} late (median)"
    );
}

#[test]
fn a_blocked_receiver_wakes_when_a_sample_arrives_from_another_thread() {
    let run = Run::new();
    let rx = run.b().receiver::<ReferenceSample>().expect("receiver");
    let prefix = run.prefix.clone();
    // Ports are !Send, so the sending thread opens its own session.
    let sender = std::thread::spawn(move || {
        let s = Session::open(&prefix, "thread").expect("open");
        let tx = s.sender::<ReferenceSample>().expect("sender");
        std::thread::sleep(Duration::from_millis(30));
        for k in 0..3 {
            tx.send(ReferenceSample {
                k,
                ..Default::default()
            })
            .expect("send");
        }
        // keep the publisher alive until the receiver got everything
        std::thread::sleep(Duration::from_millis(300));
    });
    let t = Instant::now();
    let first = rx
        .recv_blocking(Duration::from_secs(5))
        .expect("recv")
        .expect("woken by the sample");
    assert_eq!(first.k, 0);
    assert!(t.elapsed() < Duration::from_secs(2));
    // the other two may have coalesced into one wake-up: samples are not counted by events
    let second = rx.recv_blocking(Duration::from_secs(1)).expect("recv");
    let third = rx.recv_blocking(Duration::from_secs(1)).expect("recv");
    assert_eq!(
        (second.map(|s| s.k), third.map(|s| s.k)),
        (Some(1), Some(2))
    );
    sender.join().expect("sender thread");
}

#[test]
fn wait_any_reports_the_receiver_with_data() {
    let run = Run::new();
    let cmd_rx = run.b().receiver::<CommandSample>().expect("rx");
    let ctl_rx = run.b().receiver::<ControlSample>().expect("rx");
    let ctl_tx = run.a().sender::<ControlSample>().expect("tx");
    let soon = monotonic_ns() + 5_000_000;
    assert!(!wait_any(&[&cmd_rx, &ctl_rx], soon).expect("wait"));
    ctl_tx.send(ControlSample::stop(u64::MAX)).expect("send");
    let later = monotonic_ns() + 1_000_000_000;
    assert!(wait_any(&[&cmd_rx, &ctl_rx], later).expect("wait"));
    assert_eq!(cmd_rx.try_recv().expect("recv"), None);
    assert_eq!(
        ctl_rx.try_recv().expect("recv").map(|c| c.kind),
        Some(ControlSample::STOP)
    );
}

#[test]
fn matching_receive_drops_stale_samples() {
    let run = Run::new();
    let tx = run.a().sender::<CommandSample>().expect("tx");
    let rx = run.b().receiver::<CommandSample>().expect("rx");
    for (k, epoch) in [(1, 1), (2, 1), (2, 2), (3, 2)] {
        tx.send(CommandSample {
            k,
            epoch,
            ..Default::default()
        })
        .expect("send");
    }
    let deadline = monotonic_ns() + 100_000_000;
    let got = rx
        .recv_matching_until_ns(deadline, |c| c.epoch == 2 && c.k >= 2)
        .expect("recv")
        .expect("match");
    assert_eq!((got.k, got.epoch), (2, 2));
}

#[test]
fn history_is_opt_in() {
    let run = Run::new();
    let tx = run.a().sender::<StateSample>().expect("tx");
    tx.send(StateSample {
        k: 41,
        ..Default::default()
    })
    .expect("send");
    let plain = run.b().receiver::<StateSample>().expect("rx");
    let late = run
        .b()
        .receiver_on::<StateSample>(
            &spec::STATE,
            ReceiverOptions {
                history: 1,
                ..Default::default()
            },
        )
        .expect("rx");
    tx.send(StateSample {
        k: 42,
        ..Default::default()
    })
    .expect("send");
    let mut a = Vec::new();
    plain.drain(&mut |s| a.push(s.k)).expect("drain");
    let mut b = Vec::new();
    late.drain(&mut |s| b.push(s.k)).expect("drain");
    assert_eq!(a, vec![42]);
    assert_eq!(b, vec![41, 42]);
}

#[test]
fn a_second_publisher_may_join_for_a_hot_swap() {
    let run = Run::new();
    let old = run.a().sender::<CommandSample>().expect("old controller");
    let new = run.b().sender::<CommandSample>().expect("new controller");
    let rx = run.a().receiver::<CommandSample>().expect("plant");
    old.send(CommandSample {
        epoch: 1,
        ..Default::default()
    })
    .expect("send");
    new.send(CommandSample {
        epoch: 2,
        ..Default::default()
    })
    .expect("send");
    let mut epochs = Vec::new();
    rx.drain(&mut |c| epochs.push(c.epoch)).expect("drain");
    epochs.sort();
    assert_eq!(epochs, vec![1, 2]);
}

#[test]
fn a_wrong_payload_type_is_refused() {
    let run = Run::new();
    let _tx = run.a().sender::<StateSample>().expect("tx");
    let err = run
        .b()
        .receiver_on::<ReadySample>(&spec::STATE, ReceiverOptions::default())
        .expect_err("type mismatch must fail");
    assert!(matches!(err, IpcError::ServiceOpen { .. }), "{err}");
}

#[test]
fn bad_names_are_refused() {
    assert!(matches!(
        Session::open("no/slash", "x"),
        Err(IpcError::InvalidName { .. })
    ));
    let prefix = unique_prefix("asvtest");
    let _cleanup = Cleanup(prefix.clone());
    assert!(
        Session::open(&prefix, "").is_ok(),
        "an empty node name is allowed"
    );
    remove_prefix_files(&prefix).expect("remove");
    assert!(prefix_files(&prefix).expect("scan").is_empty());
}

#[test]
fn nodes_are_listed_and_files_are_removed_after_the_sessions_drop() {
    let prefix = unique_prefix("asvtest");
    let _cleanup = Cleanup(prefix.clone());
    {
        let a = Session::open(&prefix, "plant").expect("open");
        let b = Session::open(&prefix, "supervisor").expect("open");
        let _tx = a.sender::<StateSample>().expect("tx");
        let _rx = b.receiver::<StateSample>().expect("rx");
        let _tx2 = b.sender::<ControlSample>().expect("tx");
        let _rx2 = a.receiver::<ControlSample>().expect("rx");
        let mut names: Vec<_> = b
            .list_nodes()
            .expect("list")
            .into_iter()
            .filter(|n| n.alive())
            .map(|n| (n.name, n.pid))
            .collect();
        names.sort();
        let pid = Some(std::process::id());
        assert_eq!(
            names,
            vec![("plant".to_owned(), pid), ("supervisor".to_owned(), pid)]
        );
        assert!(a.node_alive("supervisor").expect("list"));
        assert!(!a.node_alive("controller").expect("list"));
        let files = prefix_files(&prefix).expect("scan");
        assert!(files.len() > 10);
        // Owner-only, whatever iceoryx2 would choose (it makes the global_mgmt segment 0666).
        let segments = files
            .iter()
            .filter(|f| f.to_string_lossy().ends_with(".global_mgmt"))
            .count();
        assert_eq!(
            segments, 1,
            "iceoryx2 opened the node counter asv-ipc created; if there are two, its name \
             or version changed (permissions.rs): {files:#?}"
        );
        for f in &files {
            use std::os::unix::fs::MetadataExt;
            let m = std::fs::symlink_metadata(f).expect("stat");
            let line = format!("{:o} {} {}", m.mode() & 0o7777, m.uid(), f.display());
            assert_eq!(m.mode() & 0o077, 0, "nothing for group or others: {line}");
            // SAFETY: geteuid has no preconditions.
            assert_eq!(m.uid(), unsafe { libc::geteuid() }, "ours: {line}");
        }
    }
    let leftover = prefix_files(&prefix).expect("scan");
    assert!(
        !leftover.is_empty(),
        "iceoryx2 0.10 keeps the global_mgmt segment; if not, update the docs"
    );
    assert!(remove_prefix_files(&prefix).expect("remove") >= 1);
    assert_eq!(
        prefix_files(&prefix).expect("scan"),
        Vec::<std::path::PathBuf>::new()
    );
    let stray = |dir: &str| -> Vec<String> {
        walk(std::path::Path::new(dir))
            .into_iter()
            .filter(|p| p.contains(prefix.as_str()))
            .collect()
    };
    assert_eq!(stray("/dev/shm"), Vec::<String>::new());
    assert_eq!(
        stray(&iceoryx2_root().display().to_string()),
        Vec::<String>::new()
    );
    assert!(list_nodes(&prefix).expect("list").is_empty());
}

fn walk(dir: &std::path::Path) -> Vec<String> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            out.push(p.display().to_string());
            if p.is_dir() {
                out.extend(walk(&p));
            }
        }
    }
    out
}

const CHILD_ENV: &str = "ASV_IPC_TEST_CHILD_PREFIX";

/// Not a test on its own: the body of the child process of
/// `a_killed_process_is_detected_as_dead_and_cleaned_up`.
#[test]
#[ignore = "helper process, started by another test"]
fn child_process_that_gets_killed() {
    let Ok(prefix) = std::env::var(CHILD_ENV) else {
        return;
    };
    let s = Session::open(&prefix, "victim").expect("open");
    let _tx = s.sender::<CommandSample>().expect("tx");
    let _rx = s.receiver::<StateSample>().expect("rx");
    println!("CHILD-READY");
    std::thread::sleep(Duration::from_secs(60));
}

#[test]
fn a_killed_process_is_detected_as_dead_and_cleaned_up() {
    let prefix = unique_prefix("asvtest");
    let _cleanup = Cleanup(prefix.clone());
    let sup = Session::open(&prefix, "supervisor").expect("open");
    let mut child = Command::new(std::env::current_exe().expect("test binary"))
        .args([
            "--exact",
            "child_process_that_gets_killed",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, &prefix)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn child");
    let stdout = child.stdout.take().expect("piped");
    let mut ready = false;
    for line in BufReader::new(stdout).lines() {
        if line.expect("read").contains("CHILD-READY") {
            ready = true;
            break;
        }
    }
    assert!(ready, "child never became ready");
    let child_pid = child.id();
    let victim = |nodes: &[NodeInfo]| -> Option<NodeInfo> {
        nodes.iter().find(|n| n.name == "victim").cloned()
    };
    let alive = victim(&sup.list_nodes().expect("list")).expect("victim listed");
    assert_eq!(
        (alive.status, alive.pid),
        (NodeStatus::Alive, Some(child_pid))
    );

    child.kill().expect("SIGKILL");
    child.wait().expect("reap");

    let dead = victim(&sup.list_nodes().expect("list")).expect("still listed");
    assert_eq!(dead.status, NodeStatus::Dead);
    assert_eq!(sup.cleanup_dead_nodes().expect("cleanup"), 1);
    assert!(victim(&sup.list_nodes().expect("list")).is_none());
    // its command publisher slot is free again: all 4 can be taken
    let extra: Vec<_> = (0..spec::COMMAND.max_publishers)
        .map(|_| sup.sender::<CommandSample>().expect("publisher slot"))
        .collect();
    drop(extra);
    drop(sup);
    remove_prefix_files(&prefix).expect("remove");
    assert!(prefix_files(&prefix).expect("scan").is_empty());
}

#[test]
fn custom_specs_work_for_other_payloads() {
    // A private service (the bench uses this path with its own payload type).
    const SPEC: ServiceSpec = ServiceSpec {
        name: "test/custom",
        event_name: "test/custom/event",
        subscriber_max_buffer_size: 4,
        default_buffer_size: 4,
        history_size: 0,
        max_publishers: 1,
        max_subscribers: 1,
        max_nodes: 4,
    };
    let run = Run::new();
    let tx = run.a().sender_on::<ReadySample>(&SPEC).expect("tx");
    let rx = run
        .b()
        .receiver_on::<ReadySample>(&SPEC, ReceiverOptions::default())
        .expect("rx");
    assert!(
        run.b().sender_on::<ReadySample>(&SPEC).is_err(),
        "max_publishers = 1"
    );
    tx.send(ReadySample {
        process: 9,
        epoch: 0,
        pid: 1,
        ..Default::default()
    })
    .expect("send");
    assert_eq!(
        rx.recv_blocking(Duration::from_secs(1))
            .expect("recv")
            .map(|r| r.process),
        Some(9)
    );
}

const SIGNAL_CHILD_ENV: &str = "ASV_IPC_TEST_SIGNAL_CHILD_PREFIX";

/// Not a test on its own: the body of the child process of
/// `sigterm_ends_a_blocking_wait_and_latches_termination`.
#[test]
#[ignore = "helper process, started by another test"]
fn child_process_that_gets_sigterm() {
    let Ok(prefix) = std::env::var(SIGNAL_CHILD_ENV) else {
        return;
    };
    let s = Session::open(&prefix, "signalled").expect("open");
    let rx = s.receiver::<ControlSample>().expect("rx");
    assert!(!s.termination_requested());
    println!("CHILD-READY");
    let t = Instant::now();
    let r = rx.recv_blocking(Duration::from_secs(20));
    assert!(
        matches!(r, Err(IpcError::TerminationRequested)),
        "expected TerminationRequested, got {r:?}"
    );
    assert!(t.elapsed() < Duration::from_secs(10));
    assert!(
        s.termination_requested() && termination_requested(),
        "latched"
    );
    // an already-seen signal does not abort later waits (shutdown can still drain)
    assert!(rx
        .recv_blocking(Duration::from_millis(5))
        .expect("later wait")
        .is_none());
    println!("CHILD-TERMINATED");
}

#[test]
fn sigterm_ends_a_blocking_wait_and_latches_termination() {
    let prefix = unique_prefix("asvtest");
    let _cleanup = Cleanup(prefix.clone());
    let mut child = Command::new(std::env::current_exe().expect("test binary"))
        .args([
            "--exact",
            "child_process_that_gets_sigterm",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(SIGNAL_CHILD_ENV, &prefix)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn child");
    let mut lines = BufReader::new(child.stdout.take().expect("piped")).lines();
    assert!(
        lines.any(|l| l.expect("read").contains("CHILD-READY")),
        "child never became ready"
    );
    std::thread::sleep(Duration::from_millis(50));
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(status.success());
    let terminated = lines.any(|l| l.expect("read").contains("CHILD-TERMINATED"));
    let exit = child.wait().expect("reap");
    assert!(terminated && exit.success(), "child: {exit:?}");
    remove_prefix_files(&prefix).expect("remove");
    assert!(prefix_files(&prefix).expect("scan").is_empty());
}

#[test]
fn concurrent_opens_of_the_same_services_do_not_race() {
    // Like the supervisor starting plant, controller and reference at once; repeated so that
    // services are also destroyed and re-created while others open them.
    let prefix = unique_prefix("asvtest");
    let _cleanup = Cleanup(prefix.clone());
    for _round in 0..3 {
        let barrier = std::sync::Arc::new(std::sync::Barrier::new(4));
        let threads: Vec<_> = (0..4)
            .map(|i| {
                let prefix = prefix.clone();
                let barrier = barrier.clone();
                std::thread::spawn(move || {
                    barrier.wait();
                    let s = Session::open(&prefix, &format!("p{i}")).expect("open");
                    // 4 publishers fit COMMAND and READY; STATE allows 2.
                    let _a = (i < 2).then(|| s.sender::<StateSample>().expect("state tx"));
                    let _b = s.receiver::<StateSample>().expect("state rx");
                    let _c = s.sender::<CommandSample>().expect("command tx");
                    let _d = s.receiver::<ReferenceSample>().expect("reference rx");
                    let _e = s.receiver::<ControlSample>().expect("control rx");
                    let _f = s.sender::<ReadySample>().expect("ready tx");
                    let _g = s.receiver::<AppliedSample>().expect("applied rx");
                })
            })
            .collect();
        for t in threads {
            t.join().expect("thread");
        }
    }
    remove_prefix_files(&prefix).expect("remove");
    assert!(prefix_files(&prefix).expect("scan").is_empty());
}

/// Nodes opening the same services at once, as a run's processes do at start-up: every open
/// meets services being created by the others, then ports come and go over and over while
/// the services stay. Every open must succeed (the transient outcomes are retried).
///
/// Services are never removed while another node opens them, as in a run, where the
/// supervisor holds every service for the run's life: iceoryx2 0.10 can panic in a port's
/// drop when one node opens a service that another is removing (upstream, the class of
/// eclipse-iceoryx/iceoryx2#1293; seen once here as "The ContainerHandle used as handle was
/// not created by this Container instance" when this test still removed them).
#[test]
fn concurrent_opens_of_services_in_flux_all_succeed() {
    const NODES: usize = 3;
    const ROUNDS: usize = 100;
    let prefix = unique_prefix("asvtest");
    let _cleanup = Cleanup(prefix.clone());
    use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
    /// Counts a thread in and waits for all of them (a thread that failed before never
    /// comes: the others go on after 30 s and the failure is reported).
    fn rendezvous(count: &AtomicUsize) {
        count.fetch_add(1, SeqCst);
        let give_up = Instant::now() + Duration::from_secs(30);
        while count.load(SeqCst) < NODES && Instant::now() < give_up {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let (holding, done) = (
        std::sync::Arc::new(AtomicUsize::new(0)),
        std::sync::Arc::new(AtomicUsize::new(0)),
    );
    let threads: Vec<_> = (0..NODES)
        .map(|i| {
            let prefix = prefix.clone();
            let (holding, done) = (holding.clone(), done.clone());
            std::thread::spawn(move || -> Result<()> {
                let session = Session::open(&prefix, &format!("n{i}"))?;
                let held = (
                    session.sender::<CommandSample>(),
                    session.receiver::<CommandSample>(),
                );
                rendezvous(&holding);
                let held = (held.0?, held.1?);
                let churn = || -> Result<()> {
                    for _ in 0..ROUNDS {
                        let tx = session.sender::<CommandSample>()?;
                        let rx = session.receiver::<CommandSample>()?;
                        drop((tx, rx));
                    }
                    Ok(())
                };
                let outcome = churn();
                // The last drops remove the services; nobody opens them any more.
                rendezvous(&done);
                drop(held);
                outcome
            })
        })
        .collect();
    for (i, t) in threads.into_iter().enumerate() {
        let outcome = t.join().expect("opening thread must not panic");
        assert!(
            outcome.is_ok(),
            "node n{i}: {}",
            outcome.err().map(|e| e.to_string()).unwrap_or_default()
        );
    }
}
