//! `asv tune`: a controller's parameters optimised against a documented cost, over in-process
//! simulations of one or more scenarios, by argmin's particle swarm with every swarm's
//! candidates evaluated in parallel (rayon). Pure: no files, no clock; seeded, so the same
//! seed gives the same result.
//!
//! **The cost** of parameters θ over the trajectories T (each a scenario) and the axes
//! a ∈ {x, y, ψ}, against the scenario's own PID (its `[controller.gains]`) as the reference ⁰:
//!
//! ```text
//! J(θ) = mean_{T,a} IAE_a(θ,T) / IAE_a⁰(T)
//!      + λ · mean_{T,a} TV_a(θ,T) / TV_a⁰(T)          λ = 0.1 (actuator total variation)
//!      + μ · (saturated ticks·axes) / (ticks·axes)    μ = 1   (|τ_a| at τ_max,a)
//! ```
//!
//! so the reference PID scores `1 + λ + μ·s⁰` and lower is better. A run that produces a
//! non-finite value costs [`FAILED_COST`].
//!
//! **The search space** is the unit cube, one coordinate per parameter: a parameter that
//! starts at `x₀ > 0` is `x₀·10^(4u−2)` (two decades either way, `u = ½` is the start); one that
//! starts at 0 is `c·u`, `c` the largest start of its family (so an unused integral can come
//! into play). Every parameter stays finite and non-negative. The swarm's first particle is
//! the start, so the result is never worse than it.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use argmin::core::{CostFunction, Executor, PopulationState, State};
use argmin::solver::particleswarm::{Particle, ParticleSwarm};
use asv_controller::{ControllerConfig, ControllerKind};
use rand_xoshiro::rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::sim::simulate_metrics;
use asv_node::scenario::Scenario;
use asv_run_folder::metrics_json::AxisMetrics;
pub use asv_run_folder::tune_json::{TrajectoryResult, TuneResult, TunedParam};

/// Weight of the actuator total variation in the cost.
pub const LAMBDA_TV: f64 = 0.1;
/// Weight of the saturated fraction in the cost.
pub const MU_SATURATION: f64 = 1.0;
/// The cost of a run that produced a non-finite value.
pub const FAILED_COST: f64 = 1e6;
/// Particles of the swarm (fewer when the budget is small).
pub const PARTICLES: usize = 12;
/// The smallest and largest budget (cost evaluations) `asv tune` accepts.
pub const BUDGET_LIMITS: (usize, usize) = (12, 100_000);
/// Decades either way a positive parameter may move.
const DECADES: f64 = 2.0;

/// Why tuning could not run.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// The budget is outside [`BUDGET_LIMITS`] (bad input).
    #[error("--budget: must be {lo} to {hi} evaluations, got {0}", lo = BUDGET_LIMITS.0, hi = BUDGET_LIMITS.1)]
    Budget(i64),
    /// The scenarios cannot be tuned together (bad input).
    #[error("{0}")]
    Scenarios(String),
    /// The optimiser failed.
    #[error("the optimiser: {0}")]
    Solver(String),
}

/// One tunable parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// Its key in the scenario file, e.g. `controller.gains.kp[0]`.
    pub name: String,
    /// Its starting value.
    pub start: f64,
    /// For a parameter starting at 0: the top of its linear range.
    zero_range: Option<f64>,
}

impl Param {
    /// The value at coordinate `u ∈ [0, 1]`.
    pub fn value(&self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        match self.zero_range {
            Some(c) => c * u,
            None => self.start * 10f64.powf(2.0 * DECADES * u - DECADES),
        }
    }

    /// The coordinate of its starting value.
    pub fn start_coordinate(&self) -> f64 {
        match self.zero_range {
            Some(_) => 0.0,
            None => 0.5,
        }
    }
}

/// The parameters of `kind`: PID the nine gains; Fuzzy-PID also the normalisation (error and
/// error rate) and de-normalisation (ΔK_p, ΔK_i, ΔK_d) factors.
pub fn parameters(kind: ControllerKind, c: &ControllerConfig) -> Vec<Param> {
    let mut families: Vec<(String, [f64; 3])> = vec![
        ("controller.gains.kp".into(), c.gains.kp),
        ("controller.gains.ki".into(), c.gains.ki),
        ("controller.gains.kd".into(), c.gains.kd),
    ];
    if kind == ControllerKind::FuzzyPid {
        let f = &c.fuzzy;
        for (name, v) in [
            ("error_scale", f.error_scale),
            ("error_rate_scale", f.error_rate_scale),
            ("kp_scale", f.kp_scale),
            ("ki_scale", f.ki_scale),
            ("kd_scale", f.kd_scale),
        ] {
            families.push((format!("controller.fuzzy.{name}"), v));
        }
    }
    families
        .into_iter()
        .flat_map(|(family, v)| {
            let top = v.iter().copied().fold(0.0, f64::max).max(1.0);
            (0..3).map(move |a| Param {
                name: format!("{family}[{a}]"),
                start: v[a],
                zero_range: (v[a] <= 0.0).then_some(top),
            })
        })
        .collect()
}

/// `config` with the parameters' values (in [`parameters`]' order) set.
pub fn apply(kind: ControllerKind, config: &ControllerConfig, values: &[f64]) -> ControllerConfig {
    let mut c = *config;
    let three = |i: usize| [values[3 * i], values[3 * i + 1], values[3 * i + 2]];
    c.gains.kp = three(0);
    c.gains.ki = three(1);
    c.gains.kd = three(2);
    if kind == ControllerKind::FuzzyPid {
        c.fuzzy.error_scale = three(3);
        c.fuzzy.error_rate_scale = three(4);
        c.fuzzy.kp_scale = three(5);
        c.fuzzy.ki_scale = three(6);
        c.fuzzy.kd_scale = three(7);
    }
    c
}

/// What one trajectory gives: IAE and total variation per axis, and the saturated fraction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// IAE per axis.
    pub iae: [f64; 3],
    /// Total variation of τ per axis.
    pub total_variation: [f64; 3],
    /// Saturated ticks·axes over all ticks·axes.
    pub saturated: f64,
}

/// Simulates `scenario` under `kind` with `config`.
pub fn outcome(scenario: &Scenario, kind: ControllerKind, config: &ControllerConfig) -> Outcome {
    let mut s = scenario.clone().without_swaps();
    s.controller = *config;
    let mut saturated = 0u64;
    let limit = config.pid.tau_max;
    let m = simulate_metrics(&s, kind, &mut |r| {
        saturated += (0..3)
            .filter(|&a| r.tau[a].abs() >= limit[a] * (1.0 - 1e-9))
            .count() as u64;
    });
    let ticks = s.ticks().max(1);
    let axes =
        |m: &asv_run_folder::metrics_json::Metrics| -> [AxisMetrics; 3] { [m.x, m.y, m.psi] };
    match m {
        Some(m) => {
            let a = axes(&m);
            Outcome {
                iae: a.map(|x| x.iae),
                total_variation: a.map(|x| x.total_variation),
                saturated: saturated as f64 / (3 * ticks) as f64,
            }
        }
        None => Outcome {
            iae: [f64::NAN; 3],
            total_variation: [f64::NAN; 3],
            saturated: 1.0,
        },
    }
}

/// The cost of the outcomes against the references (same order), as the module says.
pub fn cost_of(outcomes: &[Outcome], references: &[Outcome]) -> f64 {
    let n = (3 * outcomes.len()).max(1) as f64;
    let mut iae = 0.0;
    let mut tv = 0.0;
    let mut sat = 0.0;
    for (o, r) in outcomes.iter().zip(references) {
        for a in 0..3 {
            iae += o.iae[a] / r.iae[a].max(1e-12);
            tv += o.total_variation[a] / r.total_variation[a].max(1e-12);
        }
        sat += o.saturated;
    }
    let j = iae / n + LAMBDA_TV * tv / n + MU_SATURATION * sat / outcomes.len().max(1) as f64;
    if j.is_finite() {
        j
    } else {
        FAILED_COST
    }
}

/// Refuses a budget outside [`BUDGET_LIMITS`] (a negative one too, as the user gave it).
pub fn check_budget(budget: i64) -> Result<usize, TuneError> {
    let (lo, hi) = BUDGET_LIMITS;
    usize::try_from(budget)
        .ok()
        .filter(|b| (lo..=hi).contains(b))
        .ok_or(TuneError::Budget(budget))
}

/// The problem argmin minimises: coordinates in, cost out; counts evaluations for progress.
pub struct TuneProblem<'a> {
    kind: ControllerKind,
    scenarios: &'a [Scenario],
    params: Vec<Param>,
    references: Vec<Outcome>,
    evaluations: AtomicUsize,
    best: Mutex<f64>,
    progress: &'a (dyn Fn(usize, f64) + Sync),
}

impl TuneProblem<'_> {
    /// The parameter values at coordinates `u`.
    pub fn values(&self, u: &[f64]) -> Vec<f64> {
        self.params
            .iter()
            .zip(u)
            .map(|(p, u)| p.value(*u))
            .collect()
    }

    /// The outcomes of every trajectory at coordinates `u`.
    pub fn outcomes(&self, u: &[f64]) -> Vec<Outcome> {
        let values = self.values(u);
        self.scenarios
            .iter()
            .map(|s| {
                let c = apply(self.kind, &s.controller, &values);
                outcome(s, self.kind, &c)
            })
            .collect()
    }
}

impl CostFunction for TuneProblem<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, u: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        let j = cost_of(&self.outcomes(u), &self.references);
        let n = self.evaluations.fetch_add(1, Ordering::Relaxed) + 1;
        // Progress only: the result never depends on this lock or on the order of evaluations.
        let best = {
            let mut b = self.best.lock().unwrap_or_else(|e| e.into_inner());
            *b = b.min(j);
            *b
        };
        (self.progress)(n, best);
        Ok(j)
    }
}

/// A uniform number in [0, 1) from the top 53 bits.
fn unit(rng: &mut Xoshiro256PlusPlus) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// The problem by reference, so that it is still here after the executor is done with it.
struct Shared<'a>(&'a TuneProblem<'a>);

impl CostFunction for Shared<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, u: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        self.0.cost(u)
    }
}

/// How to tune.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TuneOptions {
    /// The law tuned.
    pub kind: ControllerKind,
    /// Cost evaluations at most (each simulates every trajectory once).
    pub budget: usize,
    /// Seed of the swarm's random numbers.
    pub seed: u64,
}

/// Tunes `opts.kind` on `scenarios` (the first one's controller settings are the start; the
/// others must have the same parameters). `progress(evaluations, best cost)` is called after
/// every evaluation, from any thread.
pub fn tune(
    scenarios: &[Scenario],
    opts: &TuneOptions,
    progress: &(dyn Fn(usize, f64) + Sync),
) -> Result<TuneResult, TuneError> {
    check_budget(i64::try_from(opts.budget).unwrap_or(i64::MAX))?;
    let Some(first) = scenarios.first() else {
        return Err(TuneError::Scenarios("no scenario to tune on".into()));
    };
    let params = parameters(opts.kind, &first.controller);
    let scenarios = with_controller_of(scenarios, first);
    let references: Vec<Outcome> = scenarios
        .iter()
        .map(|s| outcome(s, ControllerKind::Pid, &s.controller))
        .collect();
    let problem = TuneProblem {
        kind: opts.kind,
        scenarios: &scenarios,
        params,
        references,
        evaluations: AtomicUsize::new(0),
        best: Mutex::new(f64::INFINITY),
        progress,
    };
    let particles = PARTICLES.min(opts.budget);
    let iterations = ((opts.budget - particles) / particles) as u64;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed);
    let start_u: Vec<f64> = problem.params.iter().map(Param::start_coordinate).collect();
    let (population, start_cost) = first_population(&problem, particles, &start_u, &mut rng)?;
    let (best, best_cost) = swarm(&problem, population, particles, iterations, opts.seed)?;
    let best = best.unwrap_or(start_u.clone());
    let (best, best_cost) = match best_cost {
        c if c <= start_cost => (best, c),
        _ => (start_u.clone(), start_cost),
    };
    let values = problem.values(&best);
    Ok(TuneResult {
        controller: opts.kind.name().into(),
        parameters: problem.tuned_params(&values),
        start_cost,
        best_cost,
        trajectories: problem.trajectories(&start_u, &best),
        evaluations: problem.evaluations.load(Ordering::Relaxed),
        particles,
        iterations,
        seed: opts.seed,
    })
}

/// `scenarios`, every one with `first`'s controller settings (each at its own sampling
/// time): the start is the first scenario's law, simulated on every trajectory.
fn with_controller_of(scenarios: &[Scenario], first: &Scenario) -> Vec<Scenario> {
    scenarios
        .iter()
        .map(|s| {
            let mut s = s.clone();
            let dt = s.controller.pid.dt;
            s.controller = first.controller;
            s.controller.pid.dt = dt;
            s
        })
        .collect()
}

/// The swarm's particles: coordinates in the unit cube, their cost.
type Population = Vec<Particle<Vec<f64>, f64>>;

/// The first population: the start, then uniform points, all from the seed's `rng`, each
/// with its cost and a small random velocity. Also returns the start's cost.
fn first_population(
    problem: &TuneProblem,
    particles: usize,
    start_u: &[f64],
    rng: &mut Xoshiro256PlusPlus,
) -> Result<(Population, f64), TuneError> {
    let dims = problem.params.len();
    let mut positions = vec![start_u.to_vec()];
    while positions.len() < particles {
        positions.push((0..dims).map(|_| unit(rng)).collect());
    }
    let costs = problem
        .bulk_cost(&positions)
        .map_err(|e| TuneError::Solver(e.to_string()))?;
    let start_cost = costs[0];
    let population = positions
        .into_iter()
        .zip(costs)
        .map(|(p, c)| {
            let v = (0..dims).map(|_| unit(rng) * 0.2 - 0.1).collect();
            Particle::new(p, c, v)
        })
        .collect();
    Ok((population, start_cost))
}

/// The particle swarm from `population` over the unit cube, `iterations` times, its random
/// numbers from `seed`: the best coordinates it found (if any) and their cost.
fn swarm(
    problem: &TuneProblem,
    population: Population,
    particles: usize,
    iterations: u64,
    seed: u64,
) -> Result<(Option<Vec<f64>>, f64), TuneError> {
    let dims = problem.params.len();
    let bounds = (vec![0.0; dims], vec![1.0; dims]);
    let solver = ParticleSwarm::new(bounds, particles)
        .with_rng_generator(Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x5eed_0fa5));
    let result = Executor::new(Shared(problem), solver)
        .configure(|state: PopulationState<Particle<Vec<f64>, f64>, f64>| {
            state.population(population).max_iters(iterations)
        })
        .run()
        .map_err(|e| TuneError::Solver(e.to_string()))?;
    let state = result.state();
    let best = state.get_best_param().map(|p| p.position.clone());
    Ok((best, state.get_best_cost()))
}

impl TuneProblem<'_> {
    /// Each parameter's name with its start and tuned value.
    fn tuned_params(&self, values: &[f64]) -> Vec<TunedParam> {
        self.params
            .iter()
            .zip(values)
            .map(|(p, v)| TunedParam {
                name: p.name.clone(),
                start: p.start,
                tuned: *v,
            })
            .collect()
    }

    /// Each trajectory's IAE and cost at the start `start_u` and at the tuned `best`.
    fn trajectories(&self, start_u: &[f64], best: &[f64]) -> Vec<TrajectoryResult> {
        let start_outcomes = self.outcomes(start_u);
        let tuned_outcomes = self.outcomes(best);
        self.scenarios
            .iter()
            .enumerate()
            .map(|(i, s)| TrajectoryResult {
                scenario: s.name.clone(),
                start_iae: start_outcomes[i].iae,
                tuned_iae: tuned_outcomes[i].iae,
                start_cost: cost_of(&start_outcomes[i..=i], &self.references[i..=i]),
                tuned_cost: cost_of(&tuned_outcomes[i..=i], &self.references[i..=i]),
            })
            .collect()
    }
}

/// The scenario file `text` (the first scenario tuned on) with the tuned values, `name`
/// `<name>-<kind>-tuned`, this law as `controller.default`, and `header` (comment lines) on
/// top; the other keys, and their comments, as they were. The result is checked to load.
pub fn tuned_scenario(text: &str, result: &TuneResult, header: &str) -> Result<String, TuneError> {
    use toml_edit::{value, Array, DocumentMut, Item};
    let bad = |why: String| TuneError::Scenarios(format!("writing the tuned scenario: {why}"));
    let mut doc: DocumentMut = text
        .parse()
        .map_err(|e: toml_edit::TomlError| bad(e.to_string()))?;
    let name = doc
        .get("name")
        .and_then(Item::as_str)
        .unwrap_or("scenario")
        .to_string();
    let suffix = format!("-{}-tuned", result.controller);
    let keep = asv_node::scenario::MAX_NAME_CHARS.saturating_sub(suffix.len());
    doc["name"] = value(format!("{}{suffix}", &name[..name.len().min(keep)]));
    doc["description"] = value(format!(
        "{name} with {} parameters tuned by asv tune (see the header)",
        result.controller
    ));
    doc["controller"]["default"] = value(result.controller.as_str());
    for group in result.parameters.chunks(3) {
        // `controller.gains.kp[0]` → table path and key.
        let key = group[0].name.split('[').next().unwrap_or_default();
        let mut path: Vec<&str> = key.split('.').collect();
        let Some(leaf) = path.pop() else { continue };
        let mut item = &mut doc[path[0]];
        for p in &path[1..] {
            item = &mut item[*p];
        }
        if let Some(t) = item.as_table_mut() {
            t.decor_mut().set_suffix("  # tuned by asv tune");
        }
        item[leaf] = value(group.iter().map(|p| p.tuned).collect::<Array>());
    }
    let out = format!("{header}{doc}");
    asv_node::scenario::Scenario::parse(std::path::Path::new("(tuned)"), &out)
        .map_err(|e| bad(format!("{}: {}", e.key, e.reason)))?;
    Ok(out)
}

/// The tuned values of `result`, in [`parameters`]' order.
pub fn tuned_values(result: &TuneResult) -> Vec<f64> {
    result.parameters.iter().map(|p| p.tuned).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(name: &str, seconds: f64) -> Scenario {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../config")
            .join(name);
        Scenario::load(&path)
            .expect("a shipped scenario")
            .with_duration(seconds)
            .expect("a shorter run")
    }

    #[test]
    fn coordinates_map_to_finite_non_negative_values_and_the_start() {
        let s = scenario("circular.toml", 1.0);
        let params = parameters(ControllerKind::FuzzyPid, &s.controller);
        assert_eq!(params.len(), 24);
        let pid = parameters(ControllerKind::Pid, &s.controller);
        assert_eq!(pid.len(), 9);
        for p in &params {
            assert_eq!(p.value(p.start_coordinate()), p.start, "{}", p.name);
            for u in [0.0, 0.25, 1.0, -3.0, 7.0] {
                let v = p.value(u);
                assert!(v.is_finite() && v >= 0.0, "{}: {v}", p.name);
            }
        }
        // ki_x starts at 0 (Table 7): its range is linear from 0.
        let ki_x = &params[3];
        assert_eq!(
            (ki_x.name.as_str(), ki_x.start),
            ("controller.gains.ki[0]", 0.0)
        );
        assert_eq!(ki_x.value(1.0), 1.0);
        let kp_x = &params[0];
        assert_eq!(kp_x.value(0.0), 1.0, "two decades below 100");
        assert_eq!(kp_x.value(1.0), 10_000.0);
        // apply puts each value where parameters found it.
        let values: Vec<f64> = (0..24).map(|i| i as f64 + 0.5).collect();
        let c = apply(ControllerKind::FuzzyPid, &s.controller, &values);
        assert_eq!(c.gains.kd, [6.5, 7.5, 8.5]);
        assert_eq!(c.fuzzy.kd_scale, [21.5, 22.5, 23.5]);
        assert_eq!(parameters(ControllerKind::FuzzyPid, &c)[23].start, 23.5);
    }

    #[test]
    fn the_tuned_scenario_loads_with_the_tuned_values_to_the_bit() {
        let s = scenario("circular.toml", 5.0);
        let r = tune(
            std::slice::from_ref(&s),
            &TuneOptions {
                kind: ControllerKind::FuzzyPid,
                budget: 24,
                seed: 3,
            },
            &|_, _| {},
        )
        .expect("tunes");
        let text = tuned_scenario(s.text(), &r, "# header\n").expect("writes");
        assert!(text.starts_with("# header\n"));
        let t = Scenario::parse(std::path::Path::new("t.toml"), &text).expect("loads");
        assert_eq!(t.name, "circular-fuzzy-pid-tuned");
        assert_eq!(t.default_controller, ControllerKind::FuzzyPid);
        let got: Vec<f64> = parameters(ControllerKind::FuzzyPid, &t.controller)
            .iter()
            .map(|p| p.start)
            .collect();
        let want = tuned_values(&r);
        assert_eq!(
            got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            want.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        // Everything else is the scenario's: the vessel, the path, the limits.
        assert_eq!(t.vessel, s.vessel);
        assert_eq!(t.controller.pid, s.controller.pid);
        assert_eq!(t.controller.fuzzy.rules, s.controller.fuzzy.rules);
        assert!(text.contains("(Table 4)"), "the original comments stay");
    }

    #[test]
    fn the_reference_pid_costs_one_plus_its_variation_and_saturation_weights() {
        let s = scenario("circular.toml", 10.0);
        let o = outcome(&s, ControllerKind::Pid, &s.controller);
        let j = cost_of(&[o], &[o]);
        assert_eq!(j, 1.0 + LAMBDA_TV + MU_SATURATION * o.saturated);
        assert!(
            o.saturated > 0.0 && o.saturated < 0.1,
            "τ_x saturates at the start: {o:?}"
        );
        let broken = Outcome {
            iae: [f64::NAN; 3],
            ..o
        };
        assert_eq!(cost_of(&[broken], &[o]), FAILED_COST);
    }

    #[test]
    fn a_small_budget_lowers_the_cost_and_the_same_seed_gives_the_same_result() {
        let s = [
            scenario("circular.toml", 10.0),
            scenario("lemniscate.toml", 10.0),
        ];
        let opts = TuneOptions {
            kind: ControllerKind::Pid,
            budget: 48,
            seed: 7,
        };
        let a = tune(&s, &opts, &|_, _| {}).expect("tunes");
        assert!(
            a.best_cost < a.start_cost,
            "{} → {}",
            a.start_cost,
            a.best_cost
        );
        assert!(
            a.evaluations <= opts.budget,
            "{} evaluations",
            a.evaluations
        );
        assert_eq!(a.trajectories.len(), 2);
        let b = tune(&s, &opts, &|_, _| {}).expect("tunes");
        assert_eq!(a, b, "same seed, same result");
        let c = tune(&s, &TuneOptions { seed: 8, ..opts }, &|_, _| {}).expect("tunes");
        assert_ne!(
            a.parameters, c.parameters,
            "another seed searches elsewhere"
        );
        // The tuned values reproduce the tuned cost, against the start's PID.
        let at = |values: &[f64], kind| -> Vec<Outcome> {
            s.iter()
                .map(|sc| {
                    outcome(
                        sc,
                        kind,
                        &apply(ControllerKind::Pid, &sc.controller, values),
                    )
                })
                .collect()
        };
        let start: Vec<f64> = a.parameters.iter().map(|p| p.start).collect();
        let references = at(&start, ControllerKind::Pid);
        assert_eq!(
            cost_of(&at(&tuned_values(&a), ControllerKind::Pid), &references),
            a.best_cost
        );
        assert_eq!(cost_of(&references, &references), a.start_cost);
        assert!(matches!(
            tune(&s, &TuneOptions { budget: 3, ..opts }, &|_, _| {}),
            Err(TuneError::Budget(3))
        ));
    }
}
