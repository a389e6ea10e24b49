//! `Scenario::validate`'s checks, one small function per section of the file, each naming
//! the key it refuses (`file: key: reason`).

use super::*;

/// The checks of one file.
pub(super) struct Check<'a> {
    pub(super) path: &'a Path,
}

impl Check<'_> {
    fn err(&self, key: &str, reason: String) -> ScenarioError {
        ScenarioError {
            file: self.path.to_path_buf(),
            key: key.to_string(),
            reason,
        }
    }

    fn positive(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v > 0.0 {
            Ok(())
        } else {
            Err(self.err(key, format!("must be positive, got {v}")))
        }
    }

    fn non_negative(&self, key: &str, v: &[f64]) -> Result<(), ScenarioError> {
        match v.iter().position(|x| *x < 0.0) {
            Some(i) => Err(self.err(
                &format!("{key}[{i}]"),
                format!("must not be negative, got {}", v[i]),
            )),
            None => Ok(()),
        }
    }

    fn all_positive(&self, key: &str, v: &[f64]) -> Result<(), ScenarioError> {
        match v.iter().position(|x| *x <= 0.0) {
            Some(i) => Err(self.err(
                &format!("{key}[{i}]"),
                format!("must be positive, got {}", v[i]),
            )),
            None => Ok(()),
        }
    }

    fn whole_in(
        &self,
        key: &str,
        v: i64,
        range: std::ops::RangeInclusive<i64>,
    ) -> Result<(), ScenarioError> {
        if range.contains(&v) {
            return Ok(());
        }
        Err(self.err(
            key,
            format!(
                "must be a whole number from {} to {}, got {v}",
                range.start(),
                range.end()
            ),
        ))
    }

    /// `name`: it names output folders.
    pub(super) fn name(&self, name: &str) -> Result<(), ScenarioError> {
        if name.trim().is_empty() {
            return Err(self.err("name", "must not be empty".into()));
        }
        let name_chars = name.chars().count();
        if name_chars > MAX_NAME_CHARS {
            return Err(self.err(
                "name",
                format!(
                    "must be at most {MAX_NAME_CHARS} characters (it names output folders), got {name_chars}"
                ),
            ));
        }
        if !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(self.err(
                "name",
                "may only contain ASCII letters, digits, '-' and '_' (it names output folders)"
                    .into(),
            ));
        }
        Ok(())
    }

    /// `[simulation]`.
    pub(super) fn simulation(&self, sim: &SimulationFile) -> Result<(), ScenarioError> {
        self.positive("simulation.dt", sim.dt)?;
        if !(MIN_DT..=MAX_DT).contains(&sim.dt) {
            return Err(self.err(
                "simulation.dt",
                format!(
                    "must be between {} s and {} s, got {}",
                    number(MIN_DT),
                    number(MAX_DT),
                    number(sim.dt)
                ),
            ));
        }
        self.positive("simulation.duration", sim.duration)?;
        if sim.duration < sim.dt {
            return Err(self.err(
                "simulation.duration",
                format!("must be at least one tick (dt = {})", sim.dt),
            ));
        }
        check_ticks(sim.duration, sim.dt).map_err(|r| self.err("simulation.duration", r))?;
        self.whole_in("simulation.substeps", sim.substeps, 1..=MAX_SUBSTEPS)?;
        Ok(())
    }

    /// `[vessel]`: physical, so the model can be built.
    pub(super) fn vessel(&self, vessel: VesselParams) -> Result<VesselModel, ScenarioError> {
        self.positive("vessel.m", vessel.m)?;
        self.positive("vessel.iz", vessel.iz)?;
        VesselModel::new(vessel).map_err(|e| self.err("vessel.added_mass", e.to_string()))
    }

    /// `[disturbance]`.
    pub(super) fn disturbance(
        &self,
        disturbance: Option<DisturbanceFile>,
    ) -> Result<DisturbanceSpec, ScenarioError> {
        if let Some(DisturbanceFile::Waves {
            hs,
            tp,
            gamma,
            components,
            ..
        }) = &disturbance
        {
            self.positive("disturbance.hs", *hs)?;
            self.positive("disturbance.tp", *tp)?;
            if !(1.0..=10.0).contains(gamma) {
                return Err(self.err(
                    "disturbance.gamma",
                    format!("must be 1 to 10 (3.3: JONSWAP's North Sea), got {gamma}"),
                ));
            }
            self.whole_in(
                "disturbance.components",
                *components,
                1..=i64::from(asv_plant::MAX_WAVE_COMPONENTS),
            )?;
        }
        let spec: DisturbanceSpec = disturbance.map(Into::into).unwrap_or_default();
        match spec {
            DisturbanceSpec::GaussMarkov {
                time_constant,
                sigma,
                ..
            } => {
                self.all_positive("disturbance.time_constant", &time_constant)?;
                self.non_negative("disturbance.sigma", &sigma)?;
            }
            DisturbanceSpec::Sinusoid { frequency, .. } => {
                self.non_negative("disturbance.frequency", &frequency)?;
            }
            DisturbanceSpec::None
            | DisturbanceSpec::Constant { .. }
            | DisturbanceSpec::Waves { .. } => {}
        }
        Ok(spec)
    }

    /// `[reference]`.
    pub(super) fn reference(&self, reference: TrajectoryFile) -> Result<Trajectory, ScenarioError> {
        let trajectory: Trajectory = reference.into();
        match trajectory {
            Trajectory::Circle { radius, omega, .. } => {
                self.positive("reference.radius", radius)?;
                if omega == 0.0 {
                    return Err(self.err("reference.omega", "must not be zero".into()));
                }
            }
            Trajectory::Lemniscate { a, omega, .. } => {
                self.positive("reference.a", a)?;
                if omega == 0.0 {
                    return Err(self.err("reference.omega", "must not be zero".into()));
                }
            }
        }
        Ok(trajectory)
    }

    /// `[controller]`: limits, filters and both laws' gains.
    pub(super) fn controller(&self, c: &ControllerFile) -> Result<(), ScenarioError> {
        self.all_positive("controller.tau_max", &c.tau_max)?;
        self.positive("controller.derivative_bandwidth", c.derivative_bandwidth)?;
        self.positive(
            "controller.bumpless_time_constant",
            c.bumpless_time_constant,
        )?;
        self.non_negative("controller.gains.kp", &c.gains.kp)?;
        self.non_negative("controller.gains.ki", &c.gains.ki)?;
        self.non_negative("controller.gains.kd", &c.gains.kd)?;
        self.all_positive("controller.fuzzy.error_scale", &c.fuzzy.error_scale)?;
        self.all_positive(
            "controller.fuzzy.error_rate_scale",
            &c.fuzzy.error_rate_scale,
        )?;
        self.non_negative("controller.fuzzy.kp_scale", &c.fuzzy.kp_scale)?;
        self.non_negative("controller.fuzzy.ki_scale", &c.fuzzy.ki_scale)?;
        self.non_negative("controller.fuzzy.kd_scale", &c.fuzzy.kd_scale)?;
        Ok(())
    }

    /// `[realtime]`, whose hang timeout is at least two ticks of `dt`.
    pub(super) fn realtime(&self, rt: &RealtimeFile, dt: f64) -> Result<(), ScenarioError> {
        if !(rt.command_deadline > 0.0 && rt.command_deadline < 1.0) {
            return Err(self.err(
                "realtime.command_deadline",
                format!(
                    "must be a fraction of the tick strictly between 0 and 1, got {}",
                    rt.command_deadline
                ),
            ));
        }
        self.whole_in(
            "realtime.max_restarts",
            rt.max_restarts,
            0..=MAX_RESTARTS_LIMIT,
        )?;
        if !(rt.restart_window > 0.0 && rt.restart_window <= RESTART_WINDOW_LIMIT) {
            return Err(self.err(
                "realtime.restart_window",
                format!(
                    "must be positive and at most {RESTART_WINDOW_LIMIT} s, got {}",
                    rt.restart_window
                ),
            ));
        }
        let min_hang = 2.0 * dt;
        if !(rt.hang_timeout >= min_hang && rt.hang_timeout <= HANG_TIMEOUT_LIMIT) {
            return Err(self.err(
                "realtime.hang_timeout",
                format!(
                    "must be between two ticks ({min_hang} s) and {HANG_TIMEOUT_LIMIT} s, got {}",
                    rt.hang_timeout
                ),
            ));
        }
        Ok(())
    }

    /// `[[swap]]`: inside the run, one per tick; the schedule and the swaps as asked.
    pub(super) fn swaps(
        &self,
        swap: &[SwapFile],
        sim: &SimulationFile,
    ) -> Result<(Vec<ScheduledSwap>, Vec<SwapOrigin>), ScenarioError> {
        if swap.len() > MAX_SCHEDULED_SWAPS {
            return Err(self.err(
                "swap",
                format!(
                    "{} scheduled swaps; at most {MAX_SCHEDULED_SWAPS} per run (each is a standby controller process)",
                    swap.len()
                ),
            ));
        }
        let ticks = ticks_of(sim.duration, sim.dt);
        let end = format!("simulation.duration = {} s", number(sim.duration));
        let mut requested = Vec::with_capacity(swap.len());
        for (i, sw) in swap.iter().enumerate() {
            let key = format!("swap[{i}].at");
            self.positive(&key, sw.at)?;
            let origin = SwapOrigin::new(key, sw.at, sim.dt, sw.controller);
            if let Some(reason) = origin.problem(sim.dt, ticks, &end) {
                return Err(self.err(&origin.key, reason));
            }
            requested.push(origin);
        }
        let swaps = schedule(&requested).map_err(|t| {
            self.err(
                "swap",
                format!("two swaps at the same tick {t}; give each its own time"),
            )
        })?;
        Ok((swaps, requested))
    }
}
