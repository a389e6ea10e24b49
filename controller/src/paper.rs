//! The paper's two laws behind one type: a PID (eq. 15) and the Mamdani Fuzzy-PID (eq. 14)
//! that retunes the same PID's gains every tick, with bumpless take-over and resume.

use crate::fuzzy;
use crate::law::{ControlInput, Controller, Handover, Predecessor};
use crate::pid::{Command, Gains, Pid, PidConfig, PidState};
use crate::{tracking_error, ControllerKind, FuzzyConfig, AXES};

/// Everything both controllers are built from (one scenario file holds it all).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig {
    /// Sampling time, saturation and derivative filter.
    pub pid: PidConfig,
    /// Nominal gains `K₀` (Table 7): the PID's gains and the Fuzzy-PID's baseline.
    pub gains: Gains,
    /// The Fuzzy-PID scheduler.
    pub fuzzy: FuzzyConfig,
}

/// A controller instance: kind, law and state.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperController {
    kind: ControllerKind,
    pid: Pid,
    gains: Gains,
    fuzzy: FuzzyConfig,
    /// What it was built from, to rebuild a predecessor of the other kind at a swap.
    config: ControllerConfig,
    /// The loop's error rate while in standby, for [`Controller::resume`].
    observer: RateObserver,
}

impl PaperController {
    /// A controller of `kind` at rest.
    pub fn new(kind: ControllerKind, config: &ControllerConfig) -> Self {
        Self {
            kind,
            pid: Pid::new(config.pid),
            gains: config.gains,
            fuzzy: config.fuzzy,
            config: *config,
            observer: RateObserver::new(config),
        }
    }

    /// Its kind.
    pub fn kind(&self) -> ControllerKind {
        self.kind
    }

    /// The hand-over state after the last step.
    pub fn state(&self) -> &PidState {
        self.pid.state()
    }

    /// The gains this controller uses for error `e` and filtered rate `de`:
    /// `K₀` for PID, `max(0, K₀ + G·y)` per axis and gain for Fuzzy-PID.
    pub fn scheduled_gains(&self, e: &[f64; 3], de: &[f64; 3]) -> Gains {
        match self.kind {
            ControllerKind::Pid => self.gains,
            ControllerKind::FuzzyPid => {
                let f = &self.fuzzy;
                let k0 = &self.gains;
                let mut g = Gains::default();
                for i in AXES {
                    let e_n = e[i] / f.error_scale[i];
                    let de_n = de[i] / f.error_rate_scale[i];
                    let y_p = fuzzy::infer(&f.rules.kp, e_n, de_n);
                    let y_i = fuzzy::infer(&f.rules.ki, e_n, de_n);
                    let y_d = fuzzy::infer(&f.rules.kd, e_n, de_n);
                    g.kp[i] = (k0.kp[i] + f.kp_scale[i] * y_p).max(0.0);
                    g.ki[i] = (k0.ki[i] + f.ki_scale[i] * y_i).max(0.0);
                    g.kd[i] = (k0.kd[i] + f.kd_scale[i] * y_d).max(0.0);
                }
                g
            }
        }
    }

    /// One tick: the command for reference `eta_ref` and measured pose `eta` (m, m, rad).
    #[inline]
    pub fn command(&mut self, eta_ref: &[f64; 3], eta: &[f64; 3]) -> Command {
        let e = tracking_error(eta_ref, eta);
        let de = self.pid.update_derivative(&e);
        let gains = self.scheduled_gains(&e, &de);
        let tau = self.pid.step(&e, &de, eta[2], &gains);
        Command {
            tau,
            gains,
            error: e,
            error_rate: de,
        }
    }

    /// The body-frame command this instance would give for these inputs, before saturation,
    /// without changing its state.
    fn preview_unsaturated(&self, eta_ref: &[f64; 3], eta: &[f64; 3]) -> [f64; 3] {
        let mut probe = self.clone();
        let e = tracking_error(eta_ref, eta);
        let de = probe.pid.update_derivative(&e);
        let gains = probe.scheduled_gains(&e, &de);
        probe.pid.unsaturated(&e, &de, eta[2], &gains)
    }

    /// Takes over from `previous` (another instance, of any kind, holding its state after the
    /// last tick it commanded) for the inputs of the first tick this instance commands.
    ///
    /// Bumpless transfer: the state (integrators, derivative filter, previous error) is taken
    /// over, and the difference between the command `previous` would have given now and the
    /// one this instance gives becomes an offset that decays with
    /// `bumpless_time_constant`. So the first command is exactly the old controller's next
    /// one, and the new law takes over smoothly; for the same kind the offset is zero.
    pub fn take_over_from(
        &mut self,
        previous: &PaperController,
        eta_ref: &[f64; 3],
        eta: &[f64; 3],
    ) {
        self.pid.restore(*previous.state());
        let want = previous.preview_unsaturated(eta_ref, eta);
        let have = self.preview_unsaturated(eta_ref, eta);
        let mut bias = previous.state().bias;
        for i in AXES {
            bias[i] += want[i] - have[i];
        }
        self.pid.set_bias(bias);
    }

    /// Starts this (fresh) instance so that its first command equals `tau_applied`, the command
    /// last applied to the vessel, when the previous instance died without handing over its
    /// state: the integrators are back-calculated for the current error (axes with `K_i > 0`),
    /// and what they cannot absorb becomes a decaying offset as in [`PaperController::take_over_from`].
    pub fn start_bumpless(&mut self, eta_ref: &[f64; 3], eta: &[f64; 3], tau_applied: &[f64; 3]) {
        let e = tracking_error(eta_ref, eta);
        let de = [0.0; 3];
        let gains = self.scheduled_gains(&e, &de);
        self.pid
            .back_calculate(&e, &de, eta[2], &gains, tau_applied);
        // Whatever offset this instance carried (e.g. from shadowing) is replaced, not added to.
        self.pid.set_bias([0.0; 3]);
        let have = self.preview_unsaturated(eta_ref, eta);
        let mut bias = [0.0; 3];
        for i in AXES {
            bias[i] = tau_applied[i] - have[i];
        }
        self.pid.set_bias(bias);
    }

    /// Starts this (fresh) instance after a previous one failed, from what the plant last
    /// applied: `tau_applied` (the held command, or zero under the zero failsafe), and the
    /// state `before` that the last *accepted* command carried, `gap_ticks` ticks ago.
    ///
    /// The first command equals `tau_applied` (integrators back-calculated, the remainder a
    /// decaying offset); the derivative filter is reconstructed from `before` (see
    /// [`Pid::seed_derivative`]) so the ticks after it continue smoothly. The old integrators
    /// are not trusted: the instance that carried them has just failed.
    pub fn resume_from(
        &mut self,
        eta_ref: &[f64; 3],
        eta: &[f64; 3],
        tau_applied: &[f64; 3],
        before: &PidState,
        gap_ticks: u64,
    ) {
        let e = tracking_error(eta_ref, eta);
        self.pid.restore(PidState::default());
        self.pid.seed_derivative(before, &e, gap_ticks);
        let de = self.pid.clone().update_derivative(&e);
        let gains = self.scheduled_gains(&e, &de);
        self.pid
            .back_calculate_integrals(&e, &de, eta[2], &gains, tau_applied);
        let have = self.preview_unsaturated(eta_ref, eta);
        let mut bias = [0.0; 3];
        for i in AXES {
            bias[i] = tau_applied[i] - have[i];
        }
        self.pid.set_bias(bias);
    }
}

/// Follows the tracking error of a loop this instance does not command yet (a standby
/// started after a failure), with the same derivative filter the controller uses, so that on
/// take-over ([`PaperController::resume_from`]) its filter is warm with what the loop really did, not a
/// guess across the ticks it did not see.
#[derive(Debug, Clone, PartialEq)]
pub struct RateObserver {
    pid: Pid,
    last_k: Option<u64>,
}

impl RateObserver {
    /// An observer with the controller's filter settings.
    pub fn new(config: &ControllerConfig) -> Self {
        Self {
            pid: Pid::new(config.pid),
            last_k: None,
        }
    }

    /// Starts from the state `before` a command for tick `k` carried (the last accepted one),
    /// unless newer observations are already in.
    pub fn seed(&mut self, k: u64, before: &PidState) {
        if self.last_k.is_none_or(|j| j < k) {
            self.pid.restore(*before);
            self.last_k = Some(k);
        }
    }

    /// The error at tick `k` (ticks not seen in between are interpolated, as in
    /// [`Pid::seed_derivative`]). Older ticks are ignored.
    pub fn observe(&mut self, k: u64, eta_ref: &[f64; 3], eta: &[f64; 3]) {
        let e = tracking_error(eta_ref, eta);
        match self.last_k {
            Some(j) if k <= j => return,
            Some(j) => {
                let before = *self.pid.state();
                self.pid.seed_derivative(&before, &e, k - j);
                self.pid.update_derivative(&e);
            }
            None => {
                self.pid.update_derivative(&e);
            }
        }
        let s = *self.pid.state();
        self.pid.restore(PidState {
            previous_error: e,
            has_previous: true,
            ..s
        });
        self.last_k = Some(k);
    }

    /// The newest tick observed (or seeded) and the filter state after it.
    pub fn state(&self) -> Option<(u64, PidState)> {
        self.last_k.map(|k| (k, *self.pid.state()))
    }
}

impl Controller for PaperController {
    fn name(&self) -> &str {
        self.kind.name()
    }

    #[inline]
    fn step(&mut self, input: &ControlInput) -> Command {
        self.command(&input.eta_ref, &input.eta)
    }

    /// The [`PidState`], 100 bytes (it always fits).
    fn handover(&self) -> Handover {
        Handover::freeze(self.pid.state()).unwrap_or_default()
    }

    fn restore(&mut self, handover: &Handover) -> bool {
        let state = handover.thaw::<PidState>();
        if let Ok(s) = state {
            self.pid.restore(s);
        }
        state.is_ok()
    }

    /// A predecessor of either built-in kind is rebuilt from its hand-over state, so the first
    /// command is exactly the one it would have given ([`PaperController::take_over_from`]);
    /// any other law (or a block that is not a [`PidState`]) is continued from its last
    /// command.
    fn take_over(&mut self, previous: &Predecessor<'_>, input: &ControlInput) {
        let kind = ControllerKind::from_name(previous.name);
        match (kind, previous.handover.thaw::<PidState>()) {
            (Some(kind), Ok(state)) => {
                let mut old = PaperController::new(kind, &self.config);
                old.pid.restore(state);
                self.take_over_from(&old, &input.eta_ref, &input.eta);
            }
            _ => self.start_bumpless(&input.eta_ref, &input.eta, &previous.tau),
        }
    }

    /// Only a [`PidState`] block seeds the observer; another law's is ignored.
    fn seed(&mut self, k: u64, handover: &Handover) {
        if let Ok(state) = handover.thaw::<PidState>() {
            self.observer.seed(k, &state);
        }
    }

    fn observe(&mut self, input: &ControlInput) {
        self.observer.observe(input.k, &input.eta_ref, &input.eta);
    }

    /// The derivative filter continues from the error rate observed up to the newest tick
    /// before this one ([`PaperController::resume_from`]); with nothing observed it starts
    /// at rest ([`PaperController::start_bumpless`]).
    fn resume(&mut self, input: &ControlInput, tau_applied: &[f64; 3]) {
        match self.observer.state().filter(|(j, _)| *j < input.k) {
            Some((j, before)) => self.resume_from(
                &input.eta_ref,
                &input.eta,
                tau_applied,
                &before,
                input.k - j,
            ),
            None => self.start_bumpless(&input.eta_ref, &input.eta, tau_applied),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ssa, RuleBases};
    use std::f64::consts::{PI, TAU};

    /// Purpose-built gains for these tests, not the paper's (those are in
    /// `config/circular.toml`, which `asv-testkit` reads; it cannot serve here, as these unit
    /// tests are a second copy of this crate whose types are not the testkit's).
    fn test_config() -> ControllerConfig {
        ControllerConfig {
            pid: PidConfig {
                dt: 0.01,
                tau_max: [20.0, 20.0, 5.0],
                derivative_bandwidth: 20.0,
                bumpless_time_constant: 1.0,
            },
            gains: Gains {
                kp: [100.0, 100.0, 1.0],
                ki: [0.0, 0.0, 1.0],
                kd: [100.0, 100.0, 1.0],
            },
            fuzzy: FuzzyConfig {
                error_scale: [1.0, 1.0, 0.5],
                error_rate_scale: [0.5, 0.5, 0.5],
                kp_scale: [200.0, 200.0, 3.0],
                ki_scale: [5.0, 5.0, 3.0],
                kd_scale: [200.0, 200.0, 3.0],
                rules: RuleBases::default(),
            },
        }
    }

    #[test]
    fn ssa_wraps_into_half_open_interval() {
        assert_eq!(ssa(PI), -PI);
        assert_eq!(ssa(-PI), -PI);
        assert!((ssa(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((ssa(-7.0) - (-7.0 + TAU)).abs() < 1e-12);
        for i in -1000..1000 {
            let a = ssa(i as f64 * 0.0377);
            assert!((-PI..PI).contains(&a));
        }
    }

    #[test]
    fn fuzzy_gains_are_never_negative() {
        // Scales larger than K₀ so that K₀ + G·y would go negative without the max(0, ·).
        let c = PaperController::new(ControllerKind::FuzzyPid, &test_config());
        let mut saw_zero = false;
        for i in 0..=20 {
            for j in 0..=20 {
                let e = [-2.0 + 0.2 * i as f64; 3];
                let de = [-2.0 + 0.2 * j as f64; 3];
                let g = c.scheduled_gains(&e, &de);
                for v in g.as_log_order() {
                    assert!(v >= 0.0 && v.is_finite(), "{g:?}");
                    saw_zero |= v == 0.0;
                }
            }
        }
        assert!(saw_zero, "the clamp at zero was exercised");
    }

    #[test]
    fn pid_reports_its_nominal_gains_and_fuzzy_retunes_them() {
        let cfg = test_config();
        let mut pid = PaperController::new(ControllerKind::Pid, &cfg);
        let mut fz = PaperController::new(ControllerKind::FuzzyPid, &cfg);
        let (r, x) = ([0.5, -0.3, 0.2], [0.0; 3]);
        assert_eq!(pid.command(&r, &x).gains, cfg.gains);
        assert_ne!(fz.command(&r, &x).gains, cfg.gains);
    }

    #[test]
    fn handover_continues_bumplessly() {
        let cfg = test_config();
        let mut a = PaperController::new(ControllerKind::Pid, &cfg);
        let mut b = PaperController::new(ControllerKind::Pid, &cfg);
        let x = [0.0; 3];
        for k in 0..50 {
            a.command(&[0.01 * k as f64, 0.0, 0.001 * k as f64], &x);
        }
        b.restore(&a.handover());
        let r = [0.5, 0.0, 0.05];
        assert_eq!(a.command(&r, &x), b.command(&r, &x));
    }

    #[test]
    fn bumpless_start_matches_the_last_applied_command() {
        let cfg = test_config();
        let mut c = PaperController::new(ControllerKind::Pid, &cfg);
        let (r, x) = ([0.01, -0.02, 0.3], [0.0, 0.0, 0.1]);
        let last = [1.5, -0.5, 0.8];
        c.start_bumpless(&r, &x, &last);
        let cmd = c.command(&r, &x);
        for i in AXES {
            assert!((cmd.tau[i] - last[i]).abs() < 1e-12, "{:?}", cmd.tau);
        }
    }

    #[test]
    fn bumpless_start_ignores_an_earlier_offset() {
        let cfg = test_config();
        let mut c = PaperController::new(ControllerKind::Pid, &cfg);
        let (r, x) = ([0.3, -0.2, 0.3], [0.0, 0.0, 0.1]);
        c.start_bumpless(&r, &x, &[5.0, -3.0, 1.0]);
        c.command(&r, &x);
        let last = [1.5, -0.5, 0.8];
        c.start_bumpless(&r, &x, &last);
        let cmd = c.command(&r, &x);
        for i in AXES {
            assert!((cmd.tau[i] - last[i]).abs() < 1e-12, "{:?}", cmd.tau);
        }
    }

    /// A restart resumes from the held command, and the ticks after it change no more than
    /// the uninterrupted controller's do: the derivative filter is warm.
    #[test]
    fn resume_after_a_failure_is_smooth() {
        let cfg = test_config();
        let track = |k: usize| {
            let t = k as f64 * 0.01;
            (
                [0.5 * t.sin(), 0.3 * t, 0.2 * t],
                [0.45 * t.sin(), 0.29 * t, 0.19 * t],
            )
        };
        for kind in [ControllerKind::Pid, ControllerKind::FuzzyPid] {
            for gap in [1u64, 7, 23] {
                let mut old = PaperController::new(kind, &cfg);
                let mut held = [0.0; 3];
                for k in 0..300 {
                    let (r, x) = track(k);
                    held = old.command(&r, &x).tau;
                }
                let before = *old.state();
                // The uninterrupted law, for the per-tick change it makes over the restart.
                let mut reference = old.clone();
                let mut ref_taus = Vec::new();
                for k in 300..300 + gap as usize + 10 {
                    let (r, x) = track(k);
                    ref_taus.push(reference.command(&r, &x).tau);
                }
                let largest = ref_taus
                    .windows(2)
                    .flat_map(|w| (0..3).map(move |i| (w[1][i] - w[0][i]).abs()))
                    .fold(0.0, f64::max);
                let k0 = 299 + gap as usize;
                let (r, x) = track(k0);
                let mut new = PaperController::new(kind, &cfg);
                new.resume_from(&r, &x, &held, &before, gap);
                let first = new.command(&r, &x).tau;
                for i in AXES {
                    assert!(
                        (first[i] - held[i]).abs() < 1e-12,
                        "{kind} gap {gap}: {first:?} vs {held:?}"
                    );
                }
                let mut prev = first;
                for k in k0 + 1..k0 + 10 {
                    let (r, x) = track(k);
                    let tau = new.command(&r, &x).tau;
                    for i in AXES {
                        assert!(
                            (tau[i] - prev[i]).abs() <= 2.0 * largest + 1e-9,
                            "{kind} gap {gap} tick {k}: change {} vs the law's {largest}",
                            (tau[i] - prev[i]).abs()
                        );
                    }
                    prev = tau;
                }
            }
        }
    }

    /// An observer that saw every tick has exactly the controller's filter; one that missed
    /// ticks, or was seeded from a hand-over, is close.
    #[test]
    fn observer_follows_the_controllers_filter() {
        let cfg = test_config();
        let track = |k: usize| {
            let t = k as f64 * 0.01;
            (
                [0.5 * t.sin(), 0.3 * t, 3.0 * t],
                [0.45 * t.sin(), 0.2 * t, 2.9 * t],
            )
        };
        let mut c = PaperController::new(ControllerKind::Pid, &cfg);
        let mut all = RateObserver::new(&cfg);
        let mut sparse = RateObserver::new(&cfg);
        for k in 0..400 {
            let (r, x) = track(k);
            c.command(&r, &x);
            all.observe(k as u64, &r, &x);
            if k < 100 || k % 3 == 0 {
                sparse.observe(k as u64, &r, &x);
            }
            if k == 200 {
                // Seeding with an older state changes nothing once newer ticks are in.
                let before = all.state().expect("observed");
                all.seed(150, &PidState::default());
                assert_eq!(all.state(), Some(before));
            }
        }
        let (k, s) = all.state().expect("observed");
        assert_eq!(k, 399);
        assert_eq!(s.derivative, c.state().derivative);
        assert_eq!(s.previous_error, c.state().previous_error);
        let (_, sp) = sparse.state().expect("observed");
        for i in AXES {
            assert!(
                (sp.derivative[i] - s.derivative[i]).abs() < 1e-3,
                "{sp:?} vs {s:?}"
            );
        }
        let mut seeded = RateObserver::new(&cfg);
        seeded.seed(399, c.state());
        assert_eq!(seeded.state(), Some((399, *c.state())));
    }

    /// Without the seeded filter a restart ramps the derivative up from zero: the same test
    /// as above with `start_bumpless` shows the kick the seeding removes.
    #[test]
    fn start_without_a_seeded_filter_kicks() {
        let cfg = test_config();
        let track = |k: usize| {
            let t = k as f64 * 0.01;
            ([0.5 * t, 0.3 * t, 0.2 * t], [0.0, 0.0, 0.0])
        };
        let mut old = PaperController::new(ControllerKind::Pid, &cfg);
        let mut held = [0.0; 3];
        for k in 0..100 {
            let (r, x) = track(k);
            held = old.command(&r, &x).tau;
        }
        let before = *old.state();
        let (r, x) = track(100);
        let mut cold = PaperController::new(ControllerKind::Pid, &cfg);
        cold.start_bumpless(&r, &x, &held);
        let mut warm = PaperController::new(ControllerKind::Pid, &cfg);
        warm.resume_from(&r, &x, &held, &before, 1);
        let (c1, w1) = (cold.command(&r, &x).tau, warm.command(&r, &x).tau);
        let (r, x) = track(101);
        let (c2, w2) = (cold.command(&r, &x).tau, warm.command(&r, &x).tau);
        let step =
            |a: [f64; 3], b: [f64; 3]| (0..3).map(|i| (b[i] - a[i]).abs()).fold(0.0, f64::max);
        assert!(
            step(c1, c2) > 5.0 * step(w1, w2),
            "cold {:?}→{:?}, warm {:?}→{:?}",
            c1,
            c2,
            w1,
            w2
        );
    }

    #[test]
    fn take_over_between_kinds_is_bumpless_and_same_kind_is_exact() {
        let cfg = test_config();
        let track = |k: usize| {
            let t = k as f64 * 0.01;
            (
                [0.5 * t.sin(), 0.3 * t, 0.2 * t],
                [0.45 * t.sin(), 0.29 * t, 0.19 * t],
            )
        };
        for (from, to) in [
            (ControllerKind::Pid, ControllerKind::FuzzyPid),
            (ControllerKind::FuzzyPid, ControllerKind::Pid),
            (ControllerKind::Pid, ControllerKind::Pid),
        ] {
            let mut old = PaperController::new(from, &cfg);
            for k in 0..300 {
                let (r, x) = track(k);
                old.command(&r, &x);
            }
            let (r, x) = track(300);
            let mut continued = old.clone();
            let expected = continued.command(&r, &x);
            let mut new = PaperController::new(to, &cfg);
            new.take_over_from(&old, &r, &x);
            let got = new.command(&r, &x);
            for i in AXES {
                assert!(
                    (got.tau[i] - expected.tau[i]).abs() < 1e-9,
                    "{from}→{to}: {:?} vs {:?}",
                    got.tau,
                    expected.tau
                );
            }
            if from == to {
                assert_eq!(
                    new.state(),
                    continued.state(),
                    "same kind continues exactly"
                );
            }
            // The offset decays: after 5 s it is below 1 % of its start.
            let b0 = new.state().bias;
            for k in 301..801 {
                let (r, x) = track(k);
                new.command(&r, &x);
            }
            for i in AXES {
                assert!(new.state().bias[i].abs() <= 0.01 * b0[i].abs() + 1e-15);
            }
        }
    }
}
