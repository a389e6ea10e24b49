//! A vessel with credentials, against shores without the right ones and against malformed
//! payloads put straight on its keys by a raw zenoh session.

mod common;

use std::time::{Duration, Instant};

use asv_ipc::samples::{CommandSample, ReadySample, StateSample, SwapReply, SwapRequest};
use asv_ipc::Session;
use asv_remote::config::{parse_endpoint, zenoh_config, Role};
use asv_remote::keys::Keys;
use asv_remote::{credentials, wire};
use common::{free_port, shore_args, stats, vessel_args, write_file, Prefixes, Proc};
use zenoh::Wait;

const WAIT: Duration = Duration::from_secs(10);

#[test]
fn shores_with_wrong_or_no_credentials_cannot_connect() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (a, b1, b2) = (
        asv_ipc::unique_prefix("asv"),
        asv_ipc::unique_prefix("asv"),
        asv_ipc::unique_prefix("asv"),
    );
    let _files = Prefixes(vec![a.clone(), b1.clone(), b2.clone()]);
    let good = write_file(dir.path(), "good", "asv:right-one\n", 0o600);
    let wrong = write_file(dir.path(), "wrong", "asv:wrong-one\n", 0o600);
    let plant = Session::open(&a, "plant").expect("session A");
    let rx_cmd = plant.receiver::<CommandSample>().expect("commands");
    let port = free_port();
    let mut vessel = Proc::spawn("vessel", &vessel_args(&a, port, dir.path(), Some(&good)));
    assert!(
        vessel.wait_line("ready", WAIT),
        "vessel: {}",
        vessel.stderr()
    );
    let started = Instant::now();
    // A raw zenoh client without credentials is refused as well.
    let raw = std::thread::spawn(move || {
        let ep = parse_endpoint("--connect", &format!("tcp/127.0.0.1:{port}")).expect("endpoint");
        let config = zenoh_config(Role::Shore { connect: ep }, None).expect("config");
        zenoh::open(config).wait().is_err()
    });
    let mut shores = [
        Proc::spawn("wrong", &shore_args(&a, &b1, port, Some(&wrong))),
        Proc::spawn("none", &shore_args(&a, &b2, port, None)),
    ];
    for s in &mut shores {
        let status = s
            .wait_exit(Duration::from_secs(25))
            .expect("the shore gives up");
        let err = s.stderr();
        assert_eq!(status.code(), Some(1), "{}: {err}", s.name);
        assert!(
            err.contains("cannot reach tcp/127.0.0.1:"),
            "{}: {err}",
            s.name
        );
        assert!(
            !s.wait_line("ready", Duration::ZERO),
            "{} said ready",
            s.name
        );
    }
    assert!(
        raw.join().expect("raw client"),
        "a raw client without credentials got in"
    );
    assert!(started.elapsed() < Duration::from_secs(25));
    assert_eq!(
        rx_cmd.try_recv().expect("recv"),
        None,
        "no command reached A"
    );
    vessel.terminate();
    let status = vessel.wait_exit(WAIT).expect("vessel exits");
    assert!(status.success(), "{}", vessel.stderr());
    assert_eq!(stats(dir.path())["received"]["command"], 0);
}

/// A raw zenoh session with the vessel's credentials: anything can be put.
fn raw_session(creds: &std::path::Path, port: u16) -> zenoh::Session {
    let creds = credentials::load(creds).expect("credentials");
    let ep = parse_endpoint("--connect", &format!("tcp/127.0.0.1:{port}")).expect("endpoint");
    let config = zenoh_config(Role::Shore { connect: ep }, Some(&creds)).expect("config");
    zenoh::open(config).wait().expect("raw session")
}

/// Waits for the plant to receive a command of tick `k` whose `tau[0]` is `marker`.
fn wait_command(rx: &asv_ipc::Receiver<CommandSample>, k: u64, marker: f64) -> bool {
    let end = Instant::now() + WAIT;
    while Instant::now() < end {
        if let Ok(Some(c)) = rx.recv_blocking(Duration::from_millis(100)) {
            if c.k == k && c.tau[0] == marker {
                return true;
            }
        }
    }
    false
}

#[test]
fn malformed_payloads_are_refused_counted_and_good_ones_still_pass() {
    let dir = tempfile::tempdir().expect("tempdir");
    let a = asv_ipc::unique_prefix("asv");
    let _files = Prefixes(vec![a.clone()]);
    let creds = write_file(dir.path(), "creds", "asv:right-one\n", 0o600);
    let plant = Session::open(&a, "plant").expect("session A");
    let tx_state = plant.sender::<StateSample>().expect("state");
    let rx_cmd = plant
        .receiver_with_buffer::<CommandSample>(4096)
        .expect("commands");
    let port = free_port();
    let mut vessel = Proc::spawn("vessel", &vessel_args(&a, port, dir.path(), Some(&creds)));
    assert!(
        vessel.wait_line("ready", WAIT),
        "vessel: {}",
        vessel.stderr()
    );
    let z = raw_session(&creds, port);
    let keys = Keys::new(&a).expect("keys");
    let states = z
        .declare_subscriber(keys.state.clone())
        .wait()
        .expect("sub");
    // Until our subscription has reached the vessel, its puts go nowhere: repeat.
    let state = StateSample {
        k: 100,
        active_epoch: 1,
        ..Default::default()
    };
    let end = Instant::now() + WAIT;
    let seen = loop {
        tx_state.send(state).expect("state");
        if let Some(s) = states
            .recv_timeout(Duration::from_millis(100))
            .expect("recv")
        {
            break s;
        }
        assert!(Instant::now() < end, "state 100 never crossed");
    };
    let decoded = wire::decode::<StateSample>(keys.tag, &seen.payload().to_bytes());
    assert_eq!(decoded.map(|s| s.k), Ok(100));
    // The session is up both ways (a state crossed): the vessel's queryables are known.
    // Commands cross only for an epoch granted to a joined controller: join as one.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let supervisor = common::fake_supervisor(&a, 1, stop.clone());
    let ask = |req: &SwapRequest, tag: u64, within: Duration| {
        let replies = z
            .get(keys.swap.clone())
            .payload(wire::encode(tag, req))
            .timeout(within)
            .wait()
            .expect("get");
        let reply = replies.recv().ok().and_then(|r| r.result().ok().cloned());
        reply.and_then(|s| wire::decode::<SwapReply>(keys.tag, &s.payload().to_bytes()).ok())
    };
    let mut join = SwapRequest {
        id: 7,
        mode: SwapRequest::JOIN,
        bin_len: 3,
        ..SwapRequest::default()
    };
    join.bin[..3].copy_from_slice(b"raw");
    // Another run's tag, and a swap that would start a program on the vessel: no answer.
    assert!(ask(&join, keys.tag ^ 1, Duration::from_secs(1)).is_none());
    let unsafe_swap = SwapRequest {
        bin_len: 7,
        ..SwapRequest::default()
    };
    assert!(ask(&unsafe_swap, keys.tag, Duration::from_secs(1)).is_none());
    let Some(granted) = ask(&join, keys.tag, WAIT) else {
        vessel.terminate();
        let _ = vessel.wait_exit(WAIT);
        panic!("the join is not answered: {}", vessel.stderr());
    };
    assert_eq!((granted.id, granted.status, granted.epoch), (7, 0, 1));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    assert_eq!(
        supervisor.join().expect("supervisor"),
        1,
        "only the good one reached it"
    );
    let put = |key: &str, bytes: Vec<u8>| {
        z.put(key.to_owned(), bytes).wait().expect("put");
    };
    let good = |k, marker| {
        let mut c = command(k, 1);
        c.tau[0] = marker;
        wire::encode(keys.tag, &c)
    };
    // Each bad payload is followed by a good command the plant must receive: the vessel
    // keeps forwarding, and each bad one was judged on its own (not in a burst).
    let mut marker = 0.0;
    let mut sync = |what: &str| {
        marker += 1.0;
        put(&keys.command, good(100, marker));
        assert!(wait_command(&rx_cmd, 100, marker), "after {what}");
        std::thread::sleep(Duration::from_millis(15));
    };
    sync("the start");
    for (i, bytes) in malformed(keys.tag).into_iter().enumerate() {
        put(&keys.command, bytes);
        sync(&format!("malformed payload {i}"));
    }
    let plant_ready = ReadySample {
        process: ReadySample::PLANT,
        epoch: 1,
        ..Default::default()
    };
    put(&keys.ready, wire::encode(keys.tag, &plant_ready));
    sync("a forged ready");
    for _ in 0..1000 {
        put(&keys.command, good(101, 0.0));
    }
    std::thread::sleep(Duration::from_millis(50));
    sync("the flood");
    vessel.terminate();
    let status = vessel.wait_exit(WAIT).expect("vessel exits on SIGTERM");
    assert!(status.success(), "{}", vessel.stderr());
    let s = stats(dir.path());
    let r = &s["refused"];
    for (kind, n) in [
        ("size", 3),
        ("magic", 1),
        ("version", 1),
        ("run", 2),
        ("non_finite", 1),
        ("stale", 1),
        ("forged", 2),
        ("epoch", 1),
        ("unsafe", 1),
    ] {
        assert_eq!(r[kind], n, "{kind}: {s}");
    }
    let flood = r["flood"].as_u64().unwrap_or(0) + r["queue_full"].as_u64().unwrap_or(0);
    // A thousand put in a tight loop: all but the bucket's few, unless the machine spread
    // their arrival over a long stall.
    assert!(flood >= 500, "{s}");
    assert_eq!(s["received"]["ready"], 1, "{s}");
}

fn command(k: u64, epoch: u32) -> CommandSample {
    CommandSample {
        k,
        epoch,
        ..Default::default()
    }
}

/// One payload per refusal kind, for a plant at tick 100 whose active epoch is 1.
fn malformed(tag: u64) -> Vec<Vec<u8>> {
    let good = wire::encode(tag, &command(100, 1));
    let mut magic = good.clone();
    magic[..4].copy_from_slice(b"ASVX");
    let mut version = good.clone();
    version[4..8].copy_from_slice(&(asv_ipc::PAYLOAD_VERSION + 1).to_le_bytes());
    let mut nan = command(100, 1);
    nan.tau[2] = f64::NAN;
    vec![
        good[..good.len() - 8].to_vec(),
        b"hello".to_vec(),
        vec![0; 100_000],
        magic,
        version,
        wire::encode(tag ^ 0xff, &command(100, 1)),
        wire::encode(tag, &nan),
        wire::encode(tag, &command(10, 1)),
        wire::encode(tag, &command(100, 0)),
        wire::encode(tag, &command(100, 7)),
    ]
}
