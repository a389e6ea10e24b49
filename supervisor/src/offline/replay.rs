//! `asv replay`: a recorded run's states, fed open loop to a controller, and the commands it
//! would have given beside the recorded ones — a regression test of a changed controller on
//! real recorded data. Pure apart from [`ExternalLaw`]: rows in, rows out; the command line
//! owns the files.
//!
//! The inputs of tick `k` are the logged `η_k`, `ν_k` and the reference of the folder's
//! scenario at `t_k` (its derivatives are not logged; the reference must equal the logged
//! one to the bit, or the folder's scenario is not the run's). Three kinds of law:
//! - the run's own timeline: each controller instance of the log, changing where it changed,
//!   swaps taken over bumplessly and restarts resumed from the held command, as the node
//!   runtime does; a run without restarts is reproduced exactly;
//! - one built-in kind for the whole run;
//! - one external binary, answering frames over a pipe ([`asv_node::replay`]).

use asv_controller::{Command, ControlInput, Controller, ControllerKind, Predecessor};

mod error;
mod external;
pub use error::ReplayError;
pub use external::{ExternalLaw, EXIT_WITHIN, HELLO_WITHIN, REPLY_WITHIN};

use asv_node::scenario::Scenario;
use asv_run_folder::record::{write_f64, write_u64, ControllerLabel, RowFormat, TickRecord};
pub use asv_run_folder::replay_json::ReplaySummary;
use asv_run_folder::run_json::TimelineEntry;

/// One replayed tick: the recorded command beside the replayed one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayRow {
    /// Tick `k`.
    pub k: u64,
    /// `t_k`, s.
    pub t: f64,
    /// Who commanded the tick in the run.
    pub recorded_by: ControllerLabel,
    /// The command applied in the run (N, N, N·m).
    pub recorded: [f64; 3],
    /// Who gives the replayed command.
    pub replayed_by: ControllerLabel,
    /// The replayed command.
    pub replayed: [f64; 3],
}

impl ReplayRow {
    /// `replayed − recorded` per axis.
    pub fn difference(&self) -> [f64; 3] {
        std::array::from_fn(|i| self.replayed[i] - self.recorded[i])
    }

    /// Whether the replayed command equals the recorded one to the bit.
    pub fn identical(&self) -> bool {
        self.recorded
            .iter()
            .zip(&self.replayed)
            .all(|(a, b)| a.to_bits() == b.to_bits())
    }
}

/// `replay.csv`'s header.
pub const REPLAY_HEADER: &str = "tick,t,controller,tau_x,tau_y,tau_psi,controller_replay,tau_x_replay,tau_y_replay,tau_psi_replay,d_tau_x,d_tau_y,d_tau_psi";

/// `replay.csv`: one row per tick, floats as in `log.csv` (shortest round-trip form).
#[derive(Debug)]
pub struct ReplayFormat;

impl RowFormat for ReplayFormat {
    type Row = ReplayRow;
    const HEADER: &'static str = REPLAY_HEADER;
    fn write(out: &mut impl std::io::Write, r: &ReplayRow) -> std::io::Result<()> {
        write_u64(out, r.k)?;
        out.write_all(b",")?;
        write_f64(out, r.t)?;
        for (label, tau) in [(&r.recorded_by, &r.recorded), (&r.replayed_by, &r.replayed)] {
            write!(out, ",{label}")?;
            for v in tau {
                out.write_all(b",")?;
                write_f64(out, *v)?;
            }
        }
        for v in r.difference() {
            out.write_all(b",")?;
            write_f64(out, v)?;
        }
        out.write_all(b"\n")
    }
}

/// Which law answers.
pub enum Law<'a> {
    /// The run's own controllers, as its timeline says (from `run.json`, else from the log).
    Recorded(Option<Vec<TimelineEntry>>),
    /// One built-in kind from tick 0.
    Kind(ControllerKind),
    /// One law from tick 0, under its own name (an external binary's proxy).
    Other(&'a mut dyn Controller),
}

/// Accumulates the summary from the rows, in constant memory (bar the controller changes).
#[derive(Debug, Default)]
pub struct Summarizer {
    ticks: u64,
    identical: u64,
    first: Option<u64>,
    max: [f64; 3],
    sum_sq: [f64; 3],
    recorded: Vec<ControllerLabel>,
    replayed: Vec<ControllerLabel>,
}

impl Summarizer {
    /// Adds a row.
    pub fn push(&mut self, r: &ReplayRow) {
        self.ticks += 1;
        if r.identical() {
            self.identical += 1;
        } else {
            self.first.get_or_insert(r.k);
        }
        for (i, d) in r.difference().iter().enumerate() {
            // A NaN on either side is a difference as large as can be.
            let a = if d.is_nan() { f64::INFINITY } else { d.abs() };
            self.max[i] = self.max[i].max(a);
            self.sum_sq[i] += a * a;
        }
        for (list, l) in [
            (&mut self.recorded, r.recorded_by),
            (&mut self.replayed, r.replayed_by),
        ] {
            if list.last() != Some(&l) {
                list.push(l);
            }
        }
    }

    /// The summary.
    pub fn finish(&self) -> ReplaySummary {
        let n = self.ticks.max(1) as f64;
        let join = |l: &[ControllerLabel]| {
            l.iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(" → ")
        };
        ReplaySummary {
            ticks: self.ticks,
            identical_ticks: self.identical,
            first_difference: self.first,
            max_abs_difference: self.max,
            rms_difference: self.sum_sq.map(|s| (s / n).sqrt()),
            recorded: join(&self.recorded),
            replayed: join(&self.replayed),
        }
    }
}

/// The law of the recorded timeline: a built-in instance per stretch of the log.
struct Recorded<'s> {
    scenario: &'s Scenario,
    timeline: Option<Vec<TimelineEntry>>,
    current: Option<(ControllerLabel, Box<dyn Controller>)>,
}

impl Recorded<'_> {
    /// Whether the stretch starting at `k` with `label` began with a restart: as `run.json`
    /// says when there is one, else when the law stayed and only the epoch changed.
    fn restarted(&self, k: u64, label: &ControllerLabel, previous: &ControllerLabel) -> bool {
        match &self.timeline {
            Some(t) => t.iter().any(|e| e.first_tick == k && e.cause == "restart"),
            None => label.name() == previous.name(),
        }
    }

    /// Tick `input.k`, commanded by `label` in the run: a new instance where the label
    /// changes, taking over from the replayed predecessor (swap) or resuming from the command
    /// the plant held (restart), as `asv_node::controller::Instance` does.
    fn step(
        &mut self,
        label: ControllerLabel,
        input: &ControlInput,
        last_tau: &[f64; 3],
    ) -> Result<Command, ReplayError> {
        if let Some((l, law)) = &mut self.current {
            if *l == label {
                return Ok(law.step(input));
            }
        }
        let kind = ControllerKind::from_name(label.name()).ok_or_else(|| {
            ReplayError::Unsupported(format!(
                "tick {}: the run's controller `{label}` is not built in; replay it with \
                 --controller-bin PATH (its binary), or try --controller KIND",
                input.k
            ))
        })?;
        let mut next: Box<dyn Controller> = Box::new(self.scenario.controller(kind));
        let cmd = match self.current.take() {
            None => next.step(input),
            Some((previous_label, previous))
                if self.restarted(input.k, &label, &previous_label) =>
            {
                // The plant's applied sample of k − 1 seeds the new instance, which resumes
                // from the command the plant holds and gives exactly that first.
                next.seed(input.k.saturating_sub(1), &previous.handover());
                next.resume(input, last_tau);
                let mut cmd = next.step(input);
                cmd.tau = *last_tau;
                next.observe(input);
                cmd
            }
            Some((_, previous)) => {
                let p = Predecessor {
                    name: previous.name(),
                    handover: previous.handover(),
                    tau: *last_tau,
                };
                next.take_over(&p, input);
                next.step(input)
            }
        };
        self.current = Some((label, next));
        Ok(cmd)
    }
}

/// Replays `rows` (the log, in tick order) under `law`, handing every replayed tick to `sink`
/// as it completes; memory stays constant however long the log. `skipped` (sorted) are the
/// ticks the plant skipped (`timing.csv`'s `skipped`): no controller answered them in the run,
/// so none is stepped here either, and the command held is the last one, as the plant held
/// it; otherwise a replay of a run that skipped ticks differed from there on.
pub fn replay_into(
    scenario: &Scenario,
    rows: impl Iterator<Item = Result<TickRecord, ReplayError>>,
    law: Law,
    skipped: &[u64],
    sink: &mut dyn FnMut(&ReplayRow) -> Result<(), ReplayError>,
) -> Result<(), ReplayError> {
    let reference = scenario.reference();
    let mut owned;
    let (mut single, mut recorded): (Option<(ControllerLabel, &mut dyn Controller)>, _) = match law
    {
        Law::Recorded(timeline) => (
            None,
            Some(Recorded {
                scenario,
                timeline,
                current: None,
            }),
        ),
        Law::Kind(kind) => {
            owned = scenario.controller(kind);
            (Some((ControllerLabel::builtin(kind, 1), &mut owned)), None)
        }
        Law::Other(law) => {
            let label = ControllerLabel::named(law.name(), 1).ok_or_else(|| {
                ReplayError::Unsupported(format!(
                    "the controller's name `{}` is not a valid controller name",
                    law.name()
                ))
            })?;
            (Some((label, law)), None)
        }
    };
    let mut last_tau = [0.0; 3];
    for (expected_k, row) in (0u64..).zip(rows) {
        let r = row?;
        let input = recorded_input(scenario, &reference, &r, expected_k)?;
        if skipped.binary_search(&r.k).is_ok() {
            let held_by = single.as_ref().map_or(r.controller, |(l, _)| *l);
            sink(&ReplayRow {
                k: r.k,
                t: r.t,
                recorded_by: r.controller,
                recorded: r.tau,
                replayed_by: held_by,
                replayed: last_tau,
            })?;
            continue;
        }
        let (label, cmd) = match (&mut single, &mut recorded) {
            (Some((label, law)), _) => (*label, law.step(&input)),
            (None, Some(rec)) => (r.controller, rec.step(r.controller, &input, &last_tau)?),
            (None, None) => unreachable!("one of the two laws is always set"),
        };
        last_tau = cmd.tau;
        sink(&ReplayRow {
            k: r.k,
            t: r.t,
            recorded_by: r.controller,
            recorded: r.tau,
            replayed_by: label,
            replayed: cmd.tau,
        })?;
    }
    Ok(())
}

/// Tick `r`'s controller input, after checking that it is the tick due (`expected_k`) of
/// this scenario (its time and reference, to the bit).
fn recorded_input(
    scenario: &Scenario,
    reference: &asv_reference::Reference,
    r: &TickRecord,
    expected_k: u64,
) -> Result<ControlInput, ReplayError> {
    if r.k != expected_k {
        return Err(ReplayError::Mismatch(format!(
            "log.csv: tick {} where tick {expected_k} was due: a replay needs every tick",
            r.k
        )));
    }
    let t = scenario.time_of(r.k);
    let at = reference.at(t);
    if t.to_bits() != r.t.to_bits() || at.eta.map(f64::to_bits) != r.eta_ref.map(f64::to_bits) {
        return Err(ReplayError::Mismatch(format!(
            "log.csv: tick {}: the scenario gives t = {t:?}, η_ref = {:?} where the log has \
             t = {:?}, η_ref = {:?}: the scenario is not the run's (name it with --scenario)",
            r.k, at.eta, r.t, r.eta_ref
        )));
    }
    Ok(ControlInput {
        k: r.k,
        dt: scenario.dt,
        eta: r.eta,
        nu: r.nu,
        eta_ref: at.eta,
        eta_ref_dot: at.eta_dot,
        eta_ref_ddot: at.eta_ddot,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{simulate, ScheduledSwap, SimOptions};

    fn scenario() -> Scenario {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/circular.toml");
        Scenario::load(&path)
            .expect("the shipped scenario")
            .with_duration(5.0)
            .expect("a shorter run")
    }

    fn replay(s: &Scenario, log: &[TickRecord], law: Law) -> Vec<ReplayRow> {
        replay_skipping(s, log, law, &[])
    }

    fn replay_skipping(
        s: &Scenario,
        log: &[TickRecord],
        law: Law,
        skipped: &[u64],
    ) -> Vec<ReplayRow> {
        let mut out = Vec::new();
        replay_into(
            s,
            log.iter().map(|r| Ok::<_, ReplayError>(*r)),
            law,
            skipped,
            &mut |r| {
                out.push(*r);
                Ok(())
            },
        )
        .expect("replays");
        out
    }

    #[test]
    fn a_simulated_run_with_a_swap_replays_to_the_bit() {
        let s = scenario();
        let options = SimOptions {
            controller: ControllerKind::Pid,
            swaps: vec![ScheduledSwap {
                tick: 200,
                kind: ControllerKind::FuzzyPid,
            }],
        };
        let log = simulate(&s, &options);
        let rows = replay(&s, &log, Law::Recorded(None));
        assert_eq!(rows.len(), 500);
        assert!(rows.iter().all(ReplayRow::identical));
        assert_eq!(rows[200].replayed_by.to_string(), "fuzzy-pid#2");
        let mut sum = Summarizer::default();
        rows.iter().for_each(|r| sum.push(r));
        let s = sum.finish();
        assert_eq!((s.identical_ticks, s.first_difference), (500, None));
        assert_eq!(s.max_abs_difference, [0.0; 3]);
        assert_eq!(s.recorded, "pid#1 → fuzzy-pid#2");
    }

    /// A realtime run whose plant skipped ticks 300 to 302 (no controller answered them; the
    /// plant held the last command), built here as the loop runs it.
    fn a_run_skipping(s: &Scenario, skip: std::ops::Range<u64>) -> Vec<TickRecord> {
        let (mut plant, reference) = (s.plant(), s.reference());
        let mut law = s.controller(ControllerKind::Pid);
        let (mut tau, mut gains) = ([0.0; 3], [0.0; 9]);
        let label = ControllerLabel::builtin(ControllerKind::Pid, 1);
        let mut log = Vec::new();
        for k in 0..s.ticks() {
            let (t, state) = (s.time_of(k), *plant.state());
            let at = reference.at(t);
            if !skip.contains(&k) {
                let cmd = law.step(&ControlInput {
                    k,
                    dt: s.dt,
                    eta: state.eta.into(),
                    nu: state.nu.into(),
                    eta_ref: at.eta,
                    eta_ref_dot: at.eta_dot,
                    eta_ref_ddot: at.eta_ddot,
                });
                (tau, gains) = (cmd.tau, cmd.gains.as_log_order());
            }
            let (eta, nu) = (state.eta.into(), state.nu.into());
            log.push(TickRecord::new(k, t, eta, nu, at.eta, tau, gains, label));
            plant.step(tau);
        }
        log
    }

    #[test]
    fn the_ticks_the_plant_skipped_are_replayed_as_it_held_them() {
        let s = scenario();
        let log = a_run_skipping(&s, 300..303);
        let rows = replay_skipping(&s, &log, Law::Recorded(None), &[300, 301, 302]);
        assert!(
            rows.iter().all(ReplayRow::identical),
            "every tick, to the bit"
        );
        // Stepping the law on them, as the replay did, differed from there on.
        let naive = replay(&s, &log, Law::Recorded(None));
        let differ = naive.iter().filter(|r| !r.identical()).count();
        assert!(naive[..300].iter().all(ReplayRow::identical));
        assert!(differ > 150, "{differ} ticks differ");
    }

    #[test]
    fn another_controller_gives_its_own_commands_on_the_recorded_states() {
        let s = scenario();
        let log = simulate(&s, &SimOptions::single(ControllerKind::Pid));
        let rows = replay(&s, &log, Law::Kind(ControllerKind::FuzzyPid));
        // Tick 0's state is the scenario's initial one either way: the Fuzzy-PID's own first
        // command, as its closed-loop run gives it.
        let fuzzy = simulate(&s, &SimOptions::single(ControllerKind::FuzzyPid));
        assert_eq!(rows[0].replayed, fuzzy[0].tau);
        assert_eq!(rows[0].recorded, log[0].tau);
        assert!(rows.iter().any(|r| !r.identical()));
        assert!(rows
            .iter()
            .all(|r| r.replayed_by.to_string() == "fuzzy-pid#1"));
        // Open loop: every replayed command is the law's answer to the logged state, which the
        // closed-loop Fuzzy-PID run does not visit after tick 0.
        assert_ne!(rows[100].replayed, fuzzy[100].tau);
    }

    #[test]
    fn a_log_of_another_scenario_or_with_a_gap_is_refused() {
        let s = scenario();
        let mut log = simulate(&s, &SimOptions::single(ControllerKind::Pid));
        let other = s.clone().with_duration(4.0).expect("shorter");
        assert_eq!(other.ticks(), 400, "a shorter run replays its own ticks");
        log[3].eta_ref[0] += 1e-12;
        let e = replay_into(
            &s,
            log.iter().map(|r| Ok::<_, ReplayError>(*r)),
            Law::Kind(ControllerKind::Pid),
            &[],
            &mut |_| Ok(()),
        )
        .expect_err("a different reference");
        assert!(
            matches!(&e, ReplayError::Mismatch(m) if m.contains("tick 3")),
            "{e}"
        );
        log.remove(3);
        let e = replay_into(
            &s,
            log.iter().map(|r| Ok::<_, ReplayError>(*r)),
            Law::Kind(ControllerKind::Pid),
            &[],
            &mut |_| Ok(()),
        )
        .expect_err("a gap");
        assert!(
            matches!(&e, ReplayError::Mismatch(m) if m.contains("tick 3 was due")),
            "{e}"
        );
    }

    #[test]
    fn replay_csv_rows_carry_both_commands_and_their_difference() {
        let label = ControllerLabel::builtin(ControllerKind::Pid, 1);
        let row = ReplayRow {
            k: 7,
            t: 0.07,
            recorded_by: label,
            recorded: [1.0, 2.0, 3.0],
            replayed_by: ControllerLabel::builtin(ControllerKind::FuzzyPid, 1),
            replayed: [1.5, 2.0, 2.5],
        };
        let mut out = Vec::new();
        ReplayFormat::write(&mut out, &row).expect("writes");
        assert_eq!(
            String::from_utf8(out).expect("utf-8"),
            "7,0.07,pid#1,1.0,2.0,3.0,fuzzy-pid#1,1.5,2.0,2.5,0.5,0.0,-0.5\n"
        );
        assert_eq!(REPLAY_HEADER.split(',').count(), 13);
    }
}
