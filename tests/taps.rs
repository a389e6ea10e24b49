//! Monitoring tools ("taps") attach to a running run with nothing but iceoryx2: every loop
//! data service has the subscriber slots docs/protocol.md promises them.

mod support;

use asv_ipc::samples::{AppliedSample, CommandSample, ReferenceSample, StateSample};

/// The taps docs/protocol.md promises beside the run's own worst case of subscribers.
const DOCUMENTED_TAPS: usize = 4;

/// Opens `n` subscribers of `T`'s service in `session`; how many it could.
fn subscribers<T: asv_ipc::Topic>(session: &asv_ipc::Session, n: usize) -> Vec<asv_ipc::Poller<T>> {
    (0..n).map_while(|_| session.poller::<T>(64).ok()).collect()
}

#[test]
fn every_loop_data_service_takes_the_documented_taps_beside_the_runs_worst_case() {
    // The run's worst case, as docs/protocol.md counts it: four controller instances (active,
    // standby, restarted, dead and not yet cleaned up), the plant or the reference, the
    // recorder.
    let run_own = 6;
    let want = run_own + DOCUMENTED_TAPS;
    let prefix = asv_ipc::unique_prefix("taps");
    let session = asv_ipc::Session::open(&prefix, "slots").expect("a session");
    let got = [
        (
            "asv/state",
            subscribers::<StateSample>(&session, want).len(),
        ),
        (
            "asv/reference",
            subscribers::<ReferenceSample>(&session, want).len(),
        ),
        (
            "asv/command",
            subscribers::<CommandSample>(&session, want).len(),
        ),
        (
            "asv/applied",
            subscribers::<AppliedSample>(&session, want).len(),
        ),
    ];
    drop(session);
    asv_ipc::remove_prefix_files(&prefix).expect("clean up");
    for (service, n) in got {
        assert_eq!(
            n, want,
            "{service}: {run_own} subscribers of the run and {DOCUMENTED_TAPS} taps"
        );
    }
    assert_eq!(asv_ipc::spec::TAP_SUBSCRIBERS, DOCUMENTED_TAPS);
}
