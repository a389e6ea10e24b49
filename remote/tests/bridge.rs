//! End to end on loopback: a vessel bridge on prefix A beside a fake plant, a shore bridge
//! on prefix B beside a fake controller; every tick crosses both ways.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use asv_ipc::samples::{
    CommandSample, ControlSample, ControllerName, ReadySample, ReferenceSample, StateSample,
};
use asv_ipc::{ReceiverOptions, Session};
use common::{
    fake_supervisor, free_port, join_through, shore_args, stats, vessel_args, write_file, Prefixes,
    Proc,
};

const TICKS: u64 = 500;
const WAIT: Duration = Duration::from_secs(10);

fn command(k: u64, epoch: u32) -> CommandSample {
    CommandSample {
        k,
        epoch,
        name: ControllerName::new("pid").unwrap_or_default(),
        tau: [k as f64, 0.0, 0.0],
        ..Default::default()
    }
}

fn state(k: u64) -> StateSample {
    StateSample {
        k,
        active_epoch: 1,
        flags: if k + 1 == TICKS {
            StateSample::FLAG_FINAL
        } else {
            0
        },
        ..Default::default()
    }
}

/// The fake controller on B: says ready, answers every state with its command; returns the
/// ticks it saw and how many references it had.
fn controller(
    prefix: &str,
    opened: std::sync::mpsc::Sender<()>,
) -> (Vec<u64>, Vec<u64>, Vec<ControlSample>) {
    let s = Session::open(prefix, "controller-1").expect("session B");
    let states = s
        .receiver_on::<StateSample>(
            &asv_ipc::spec::STATE,
            ReceiverOptions {
                buffer_size: Some(1024),
                history: 1,
            },
        )
        .expect("states");
    let refs = s
        .receiver_on::<ReferenceSample>(
            &asv_ipc::spec::REFERENCE,
            ReceiverOptions {
                buffer_size: Some(2048),
                history: asv_ipc::spec::REFERENCE_HISTORY,
            },
        )
        .expect("references");
    let controls = s
        .poller_with_history::<ControlSample>(64, 16)
        .expect("control");
    let commands = s.sender::<CommandSample>().expect("commands");
    let ready = s.sender::<ReadySample>().expect("ready");
    ready
        .send(ReadySample {
            process: ReadySample::CONTROLLER,
            epoch: 1,
            ..Default::default()
        })
        .expect("send ready");
    opened.send(()).expect("tell the plant");
    let mut seen = Vec::new();
    while let Some(st) = states.recv_blocking(WAIT).expect("recv state") {
        seen.push(st.k);
        commands.send(command(st.k, 1)).expect("send command");
        if st.is_final() {
            break;
        }
    }
    let mut n_refs = Vec::new();
    refs.drain(&mut |r| n_refs.push(r.k)).expect("drain");
    let mut ctl = Vec::new();
    controls.drain(&mut |c| ctl.push(c)).expect("drain");
    (seen, n_refs, ctl)
}

#[test]
fn every_tick_crosses_both_ways_in_order() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (a, b) = (asv_ipc::unique_prefix("asv"), asv_ipc::unique_prefix("asv"));
    let _files = Prefixes(vec![a.clone(), b.clone()]);
    let creds = write_file(dir.path(), "creds", "asv:correct-horse\n", 0o600);
    let plant = Session::open(&a, "plant").expect("session A");
    let (tx_state, tx_ref, tx_ctl) = (
        plant.sender::<StateSample>().expect("state"),
        plant.sender::<ReferenceSample>().expect("reference"),
        plant.sender::<ControlSample>().expect("control"),
    );
    let rx_cmd = plant
        .receiver_with_buffer::<CommandSample>(4096)
        .expect("commands");
    // Published before either bridge runs: they reach the controller through the history.
    for k in 0..600 {
        tx_ref
            .send(ReferenceSample {
                k,
                ..Default::default()
            })
            .expect("ref");
    }
    tx_ctl.send(ControlSample::start(1)).expect("start");
    let port = free_port();
    let mut vessel = Proc::spawn("vessel", &vessel_args(&a, port, dir.path(), Some(&creds)));
    assert!(
        vessel.wait_line("ready", WAIT),
        "vessel ready: {}",
        vessel.stderr()
    );
    // As a reference generator that has published ahead does: serve the late joiner.
    tx_ref.update_connections().expect("update connections");
    tx_ctl.update_connections().expect("update connections");
    let mut shore_a = shore_args(&a, &b, port, Some(&creds));
    let scenario_out = dir.path().join("fetched.toml");
    shore_a.extend([
        "--scenario-out".into(),
        scenario_out.to_str().expect("utf-8").into(),
    ]);
    shore_a.extend([
        "--stats".into(),
        dir.path()
            .join("shore-stats.json")
            .to_str()
            .expect("utf-8")
            .into(),
    ]);
    let mut shore = Proc::spawn("shore", &shore_a);
    assert!(
        shore.wait_line("ready", WAIT),
        "shore ready: {}",
        shore.stderr()
    );
    assert!(std::fs::read_to_string(&scenario_out)
        .expect("scenario")
        .contains("a test scenario"));
    // Only a granted epoch's commands cross: the controller joins first, as asv join does.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let supervisor = fake_supervisor(&a, 1, stop.clone());
    let joined = join_through(&b, "pid");
    assert_eq!((joined.status, joined.epoch), (0, 1), "the join is granted");
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    assert_eq!(
        supervisor.join().expect("supervisor"),
        1,
        "one request reached it"
    );
    let ctl_b = b.clone();
    let (opened_tx, opened) = std::sync::mpsc::channel();
    let ctl = std::thread::spawn(move || controller(&ctl_b, opened_tx));
    opened.recv_timeout(WAIT).expect("controller ports open");
    let round_trips = run_plant(&tx_state, &tx_ref, &rx_cmd);
    tx_ctl.send(ControlSample::stop(TICKS - 1)).expect("stop");
    let (seen, n_refs, controls) = ctl.join().expect("controller");
    for p in [&mut vessel, &mut shore] {
        let name = p.name;
        let status = p.wait_exit(WAIT).unwrap_or_else(|| panic!("{name} exits"));
        assert!(status.success(), "{name}: {}", p.stderr());
    }
    assert_eq!(
        seen,
        (0..TICKS).collect::<Vec<_>>(),
        "every state, in order"
    );
    assert_eq!(
        n_refs,
        (0..600 + TICKS).collect::<Vec<_>>(),
        "the references held (through the history), then the live ones, once each"
    );
    assert!(controls.contains(&ControlSample::start(1)), "{controls:?}");
    report(&round_trips, dir.path());
}

/// Publishes every tick's state on the loop's 10 ms tick and waits for its command;
/// returns the round trips. (Faster than the tick, the vessel would call it a flood.)
fn run_plant(
    tx_state: &asv_ipc::Sender<StateSample>,
    tx_ref: &asv_ipc::Sender<ReferenceSample>,
    rx_cmd: &asv_ipc::Receiver<CommandSample>,
) -> Vec<Duration> {
    let mut round_trips = Vec::new();
    let t0 = Instant::now();
    for k in 0..TICKS {
        let tick = t0 + Duration::from_millis(10 * k);
        std::thread::sleep(tick.saturating_duration_since(Instant::now()));
        let ahead = ReferenceSample {
            k: 600 + k,
            ..Default::default()
        };
        tx_ref.send(ahead).expect("reference");
        let t = Instant::now();
        tx_state.send(state(k)).expect("state");
        let c = rx_cmd
            .recv_blocking(WAIT)
            .expect("recv")
            .unwrap_or_else(|| panic!("no command for tick {k} in time"));
        assert_eq!(
            (c.k, c.epoch, c.tau[0]),
            (k, 1, k as f64),
            "command of tick {k}"
        );
        round_trips.push(t.elapsed());
    }
    round_trips
}

fn report(round_trips: &[Duration], dir: &Path) {
    let mut rt = round_trips.to_vec();
    rt.sort();
    eprintln!(
        "state -> command round trip over loopback: median {:?}, p99 {:?}, max {:?}",
        rt[rt.len() / 2],
        rt[rt.len() * 99 / 100],
        rt[rt.len() - 1]
    );
    let s = stats(dir);
    assert_eq!(s["forwarded"]["state"], TICKS, "{s}");
    assert_eq!(s["forwarded"]["command"], TICKS, "{s}");
    assert_eq!(s["received"]["command"], TICKS, "{s}");
    assert!(s["forwarded"]["ready"].as_u64().unwrap_or(0) >= 1, "{s}");
    for kind in [
        "size",
        "magic",
        "version",
        "run",
        "non_finite",
        "stale",
        "flood",
        "forged",
        "epoch",
        "queue_full",
    ] {
        assert_eq!(s["refused"][kind], 0, "{kind}: {s}");
    }
}
