//! The law on the paper's vessel (read from config/circular.toml): cancellation, convergence,
//! hand-over.

mod support;

use asv_controller::{
    ControlInput, Controller, ControllerKind, PaperController, Predecessor, AXES,
};
use asv_fl_controller::{FeedbackLinearization, FlState, Table, NAME};
use asv_plant::{rotation, DisturbanceSpec, Plant, PlantOptions, VesselState};
use nalgebra::Vector3;
use support::{Case, CIRCULAR};

fn case() -> Case {
    Case::parse(CIRCULAR)
}

fn table() -> Table {
    case().table
}

/// An input far from rest, heading off the reference and turning.
fn busy_input() -> ControlInput {
    ControlInput {
        k: 7,
        dt: 0.01,
        eta: [0.4, -0.3, 2.9],
        nu: [0.45, -0.12, 0.31],
        eta_ref: [0.5, -0.1, -3.0],
        eta_ref_dot: [0.2, 0.4, 0.1],
        eta_ref_ddot: [-0.03, 0.05, 0.02],
    }
}

#[test]
fn the_command_cancels_the_model_exactly() {
    let case = case();
    let law = case.law(&table());
    let input = busy_input();
    let d = law.demand(&input);
    // The plant crate's own dynamics, given the law's force, accelerate as commanded ...
    let nu = Vector3::from(input.nu);
    let got = case.scenario.model().nu_dot(&nu, &Vector3::from(d.tau));
    for i in AXES {
        assert!(
            (got[i] - d.nu_dot[i]).abs() < 1e-12,
            "{got:?} vs {:?}",
            d.nu_dot
        );
    }
    // ... and that body acceleration is the earth-frame a = η̈_d + K_d ė + K_p e:
    // η̈ = Ṙν + Rν̇ = R(S(r)ν + ν̇).
    let g = law.settings().gains;
    let e = [0.1, 0.2, asv_controller::ssa(-3.0 - 2.9)];
    assert!(
        (d.error[2] - e[2]).abs() < 1e-15 && e[2] > 0.0,
        "heading error wrapped"
    );
    let eta_dot = rotation(input.eta[2]) * nu;
    let r = nu[2];
    let body = Vector3::new(
        d.nu_dot[0] - r * nu[1],
        d.nu_dot[1] + r * nu[0],
        d.nu_dot[2],
    );
    let eta_ddot = rotation(input.eta[2]) * body;
    for i in AXES {
        let de = input.eta_ref_dot[i] - eta_dot[i];
        assert!((d.error_rate[i] - de).abs() < 1e-15);
        let a = input.eta_ref_ddot[i] + g.kd[i] * de + g.kp[i] * e[i];
        assert!(
            (eta_ddot[i] - a).abs() < 1e-12,
            "axis {i}: {} vs {a}",
            eta_ddot[i]
        );
    }
}

#[test]
fn the_error_vanishes_on_a_constant_velocity_reference() {
    let case = case();
    let mut law = case.law(&table());
    let (v, psi_d) = ([0.3, 0.2], 0.2f64.atan2(0.3));
    // Start 1 m and 0.5 m off the line, 0.6 rad off its heading, at rest, in calm water.
    let mut plant = Plant::new(
        case.scenario.model().clone(),
        VesselState::new([-1.0, 0.5, psi_d + 0.6], [0.0; 3]),
        DisturbanceSpec::None,
        PlantOptions {
            dt: case.scenario.dt,
            substeps: 1,
        },
    );
    let mut state = *plant.state();
    let mut first = None;
    let mut last = [0.0; 3];
    for k in 0..3000u64 {
        let t = k as f64 * case.scenario.dt;
        let s = *plant.state();
        let input = ControlInput {
            k,
            dt: case.scenario.dt,
            eta: s.eta.into(),
            nu: s.nu.into(),
            eta_ref: [v[0] * t, v[1] * t, psi_d],
            eta_ref_dot: [v[0], v[1], 0.0],
            eta_ref_ddot: [0.0; 3],
        };
        let cmd = law.step(&input);
        first.get_or_insert(cmd.error);
        last = cmd.error;
        state = *plant.step(cmd.tau);
    }
    let first = first.expect("ran");
    for (e, want) in first.iter().zip([1.0, -0.5, -0.6]) {
        assert!((e - want).abs() < 1e-12, "{first:?}");
    }
    for (i, e) in last.iter().enumerate() {
        assert!(e.abs() < 1e-4, "axis {i} after 30 s: {last:?}");
    }
    let nu: [f64; 3] = state.nu.into();
    let speed = nu[0].hypot(nu[1]);
    assert!((speed - 0.3f64.hypot(0.2)).abs() < 1e-4, "{nu:?}");
}

/// The circular scenario's inputs under a PID for `ticks` ticks: the PID, the plant, and its
/// last command.
fn pid_run(case: &Case, ticks: u64) -> (PaperController, Plant, [f64; 3]) {
    let mut pid = case.scenario.controller(ControllerKind::Pid);
    let mut plant = case.scenario.plant();
    let mut tau = [0.0; 3];
    for k in 0..ticks {
        tau = pid.step(&case.input(k, &plant)).tau;
        plant.step(tau);
    }
    (pid, plant, tau)
}

#[test]
fn take_over_from_a_pid_starts_at_its_last_command_and_blends_into_the_law() {
    let case = case();
    let (pid, plant, tau) = pid_run(&case, 500);
    let input = case.input(500, &plant);
    let mut fl = case.law(&table());
    fl.take_over(
        &Predecessor {
            name: pid.name(),
            handover: pid.handover(),
            tau,
        },
        &input,
    );
    let first = fl.step(&input);
    for i in AXES {
        assert!(
            (first.tau[i] - tau[i]).abs() < 1e-12,
            "{:?} vs {tau:?}",
            first.tau
        );
    }
    // Then the offset from the law's own command decays with the bumpless time constant,
    // and what is left is the law.
    let b1 = fl.state().bias;
    assert!(
        b1.iter().any(|b| b.abs() > 0.1),
        "the laws differ here: {b1:?}"
    );
    let decay = (-case.scenario.dt / fl.settings().bumpless_time_constant).exp();
    let mut plant = plant;
    plant.step(first.tau);
    for k in 501..1000u64 {
        plant.step(fl.step(&case.input(k, &plant)).tau);
    }
    let b = fl.state().bias;
    for i in AXES {
        let want = b1[i] * decay.powi(499);
        assert!((b[i] - want).abs() <= 1e-9 * b1[i].abs(), "{b:?} vs {b1:?}");
    }
    let input = case.input(1000, &plant);
    let law_only = fl.demand(&input).tau;
    let cmd = fl.step(&input);
    for i in AXES {
        assert!(
            (cmd.tau[i] - (law_only[i] + b[i])).abs() < 1e-12,
            "axis {i}"
        );
    }
}

#[test]
fn take_over_from_the_same_law_continues_it_exactly() {
    let case = case();
    let mut plant = case.scenario.plant();
    // With an offset and an integral in the state, both of which must travel.
    let mut t = table();
    t.ki = [0.5, 0.5, 0.5];
    let mut a = case.law(&t);
    a.resume(&case.input(0, &plant), &[5.0, -5.0, 1.0]);
    let mut tau = [0.0; 3];
    for k in 0..300 {
        tau = a.step(&case.input(k, &plant)).tau;
        plant.step(tau);
    }
    let s = *a.state();
    assert!(s.bias.iter().all(|b| *b != 0.0) && s.integral.iter().all(|v| *v != 0.0));
    let h = a.handover();
    assert_eq!(
        h.thaw::<FlState>(),
        Ok(s),
        "the block holds the state to the bit"
    );
    let mut b = case.law(&t);
    b.take_over(
        &Predecessor {
            name: NAME,
            handover: h,
            tau,
        },
        &case.input(300, &plant),
    );
    for k in 300..400 {
        let input = case.input(k, &plant);
        let (ca, cb) = (a.step(&input), b.step(&input));
        assert_eq!(ca, cb, "tick {k}");
        plant.step(ca.tau);
    }
}

/// A restart after this law's own failure continues the failed instance's integral (from
/// the block the plant applied last), starts at the held command, and is then the law; a
/// foreign block (the PID's) seeds nothing.
#[test]
fn a_restart_continues_its_own_integral() {
    let case = case();
    let mut plant = case.scenario.plant();
    let mut t = table();
    t.ki = [0.5, 0.5, 0.5];
    let mut a = case.law(&t);
    let mut tau = [0.0; 3];
    for k in 0..300 {
        tau = a.step(&case.input(k, &plant)).tau;
        plant.step(tau);
    }
    let before = *a.state();
    assert!(before.integral.iter().all(|v| *v != 0.0), "{before:?}");
    let input = case.input(300, &plant);
    let mut b = case.law(&t);
    let (pid, _, _) = pid_run(&case, 10);
    b.seed(298, &pid.handover());
    b.seed(299, &a.handover());
    b.seed(200, &Default::default());
    b.resume(&input, &tau);
    assert_eq!(b.state().integral, before.integral, "the integral carried");
    let first = b.step(&input);
    for i in AXES {
        assert!(
            (first.tau[i] - tau[i]).abs() < 1e-9,
            "{:?} vs {tau:?}",
            first.tau
        );
    }
    let mut c = case.law(&t);
    c.seed(299, &pid.handover());
    c.resume(&input, &tau);
    assert_eq!(
        c.state().integral,
        [0.0; 3],
        "a foreign block seeds nothing"
    );
}

#[test]
fn resume_starts_at_the_applied_command() {
    let case = case();
    let (_, plant, _) = pid_run(&case, 300);
    let input = case.input(300, &plant);
    let held = [3.5, -1.25, 0.75];
    let mut fl: FeedbackLinearization = case.law(&table());
    // A state from an earlier life is dropped, not added to.
    fl.resume(&input, &[9.0, 9.0, 2.0]);
    fl.step(&input);
    fl.resume(&input, &held);
    let cmd = fl.step(&input);
    for i in AXES {
        assert!((cmd.tau[i] - held[i]).abs() < 1e-12, "{:?}", cmd.tau);
    }
}

#[test]
fn the_log_shows_the_gains_it_used_and_its_name() {
    let case = case();
    let t = table();
    let mut fl = case.law(&t);
    let cmd = fl.step(&busy_input());
    assert_eq!(fl.name(), "feedback-linearization");
    assert!(asv_controller::is_valid_name(fl.name()));
    assert_eq!(
        (cmd.gains.kp, cmd.gains.ki, cmd.gains.kd),
        (t.kp, t.ki, t.kd)
    );
}
