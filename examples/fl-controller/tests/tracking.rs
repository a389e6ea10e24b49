//! It is a real controller: on both shipped scenarios, with the gains the files give it, its
//! position and heading RMSE are below the PID's (paper Table 7 gains), run through the
//! controller runtime in process (`asv_node::testing`). Deterministic: the same arithmetic as
//! `asv simulate`.

mod support;

use asv_controller::ControllerKind;
use support::{run, Case, CIRCULAR, LEMNISCATE};

fn compare(text: &str) {
    let case = Case::parse(text);
    let table = case.table;
    let pid = run(&case, || case.scenario.controller(ControllerKind::Pid));
    let fl = run(&case, || case.law(&table));
    assert!(
        fl.position < pid.position && fl.psi < pid.psi,
        "{}: feedback-linearization {fl:?}, pid {pid:?}",
        case.scenario.name
    );
}

#[test]
fn beats_the_pid_on_the_circle() {
    compare(CIRCULAR);
}

#[test]
fn beats_the_pid_on_the_lemniscate() {
    compare(LEMNISCATE);
}
