//! `timing.json` assembled from what the recorder tallied and how the run went as a whole
//! (the file's format is [`asv_run_folder::timing_json`]).

use asv_run_folder::timing_json::{
    Breakdown, CpuPercent, HostNoise, LatencyStats, Memory, Mode, RestartRecord, StartupMs, Timing,
};

use super::tally::Tally;

/// What `timing.json` says beyond the recorded ticks: how the run went as a whole.
#[derive(Debug, Clone, Copy)]
pub(super) struct RunSummary<'a> {
    /// Lockstep rather than realtime.
    pub(super) lockstep: bool,
    /// The run went to its last tick.
    pub(super) complete: bool,
    /// Tick 0's absolute time and the end of the run (CLOCK_MONOTONIC ns).
    pub(super) t0: u64,
    pub(super) t_end: u64,
    pub(super) restarts: &'a [RestartRecord],
    pub(super) memory: Memory,
    pub(super) cpu: CpuPercent,
    pub(super) rt_priority: Option<i32>,
    pub(super) host: HostNoise,
    pub(super) startup: StartupMs,
}

/// `timing.json` from the tally of the written ticks and the run's summary.
pub(super) fn assemble(tally: &Tally, run: &RunSummary<'_>) -> Timing {
    let wall = run.t_end.saturating_sub(run.t0) as f64 / 1e9;
    Timing {
        mode: if run.lockstep {
            Mode::Lockstep
        } else {
            Mode::Realtime
        },
        complete: run.complete,
        ticks: tally.rows,
        deadline_misses: tally.misses,
        lost_samples: tally.lost,
        rejected_commands: tally.rejected,
        skipped_ticks: tally.skipped,
        skipped_ranges: tally.skipped_ranges.clone(),
        wake_lateness_us: LatencyStats::from_ns(&tally.hist.wake_lateness),
        loop_latency_us: LatencyStats::from_ns(&tally.hist.state_to_cmd),
        swaps: tally.swaps.clone(),
        restarts: run.restarts.to_vec(),
        failovers: Vec::new(),
        breakdown_us: Breakdown {
            state_to_controller: LatencyStats::from_ns(&tally.hist.state_to_controller),
            controller_compute: LatencyStats::from_ns(&tally.hist.compute),
            command_to_plant: LatencyStats::from_ns(&tally.hist.command_to_plant),
        },
        memory_kib: run.memory,
        cpu_percent: run.cpu,
        wall_time_s: wall,
        command_deadline_us: tally.command_budget_ns.map(|ns| ns as f64 / 1_000.0),
        ticks_per_second: if wall > 0.0 {
            tally.rows as f64 / wall
        } else {
            0.0
        },
        rt_priority: run.rt_priority,
        host: run.host,
        startup_ms: run.startup,
        remote: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::timing_table;
    use asv_controller::ControllerKind;
    use asv_run_folder::timing_json::*;
    use hdrhistogram::Histogram;

    const S: u64 = 1_000_000_000;

    /// 1, 2, …, 1000 ns: below 2048 the histogram is exact, so every percentile is known.
    fn one_to_a_thousand_ns() -> Histogram<u64> {
        let mut h = Histogram::<u64>::new(3).expect("3 significant digits is valid");
        for v in 1..=1000 {
            h.record(v).expect("in range");
        }
        h
    }

    fn summary(restarts: &[RestartRecord]) -> RunSummary<'_> {
        RunSummary {
            lockstep: false,
            complete: false,
            t0: 5 * S,
            t_end: 7 * S,
            restarts,
            memory: Memory {
                plant: 1,
                controller: 2,
                reference: 3,
                supervisor: 4,
            },
            cpu: CpuPercent {
                plant: 12.3,
                controller: 9.5,
                reference: 0.5,
                supervisor: 3.0,
            },
            rt_priority: Some(30),
            host: HostNoise {
                steal_percent: 12.5,
                involuntary_context_switches: ContextSwitches {
                    plant: 5,
                    controller: 6,
                    reference: 7,
                    supervisor: 8,
                },
            },
            startup: StartupMs::from_milestones(
                S,
                &[(S + 1_000_000, S + 3_000_000, S + 6_000_000)],
                S + 10_000_000,
            ),
        }
    }

    #[test]
    fn percentiles_come_from_the_samples_in_microseconds() {
        let l = LatencyStats::from_ns(&one_to_a_thousand_ns());
        assert_eq!(
            l,
            LatencyStats {
                samples: 1000,
                p50: 0.5,
                p90: 0.9,
                p99: 0.99,
                p999: 0.999,
                max: 1.0,
            }
        );
        let empty = Histogram::<u64>::new(3).expect("3 significant digits is valid");
        assert_eq!(LatencyStats::from_ns(&empty), LatencyStats::default());
    }

    #[test]
    fn counts_restarts_and_memory_are_carried_through() {
        let mut tally = Tally::new(asv_run_folder::record::ControllerLabel::builtin(
            ControllerKind::Pid,
            1,
        ));
        tally.rows = 400;
        tally.misses = 3;
        tally.lost = 7;
        tally.rejected = 2;
        tally.skipped = 5;
        tally.skipped_ranges = vec![[10, 12], [20, 21]];
        tally.hist.state_to_cmd = one_to_a_thousand_ns();
        tally.swaps.push(SwapRecord {
            tick: 100,
            from: "pid#1".into(),
            to: "fuzzy-pid#2".into(),
            command_jump: 0.25,
            largest_change_before: 1.5,
        });
        let restarts = [RestartRecord {
            tick: 50,
            process: "reference".into(),
            reason: "ended with exit code 3".into(),
        }];
        let t = assemble(&tally, &summary(&restarts));
        assert_eq!(t.mode, Mode::Realtime);
        assert!(!t.complete);
        assert_eq!(
            (t.ticks, t.deadline_misses, t.lost_samples),
            (400, 3, 7),
            "rows, misses, lost"
        );
        assert_eq!((t.rejected_commands, t.skipped_ticks), (2, 5));
        assert_eq!(t.skipped_ranges, vec![[10, 12], [20, 21]]);
        assert_eq!(t.loop_latency_us.samples, 1000);
        assert_eq!(t.wake_lateness_us, LatencyStats::default());
        assert_eq!(t.swaps, tally.swaps);
        assert_eq!(t.restarts, restarts.to_vec());
        assert_eq!(t.memory_kib.controller, 2);
        assert_eq!((t.wall_time_s, t.ticks_per_second), (2.0, 200.0));
        assert_eq!(t.rt_priority, Some(30));
    }

    #[test]
    fn host_noise_and_cpu_are_carried_through_and_older_files_read_them_as_zeros() {
        let tally = Tally::new(asv_run_folder::record::ControllerLabel::builtin(
            ControllerKind::Pid,
            1,
        ));
        let t = assemble(&tally, &summary(&[]));
        assert_eq!(t.host.steal_percent, 12.5);
        assert_eq!(t.host.involuntary_context_switches.controller, 6);
        let mut json: serde_json::Value = serde_json::to_value(&t).expect("serialises");
        let back: Timing = serde_json::from_value(json.clone()).expect("reads back");
        assert_eq!(back, t);
        assert_eq!(t.cpu_percent.plant, 12.3);
        let fields = json.as_object_mut().expect("an object");
        fields.remove("host");
        fields.remove("cpu_percent");
        let old: Timing = serde_json::from_value(json).expect("a file without host reads");
        assert_eq!(old.host, HostNoise::default());
        assert_eq!(old.cpu_percent, CpuPercent::default());
    }

    #[test]
    fn startup_phases_follow_the_last_process_and_add_up_to_the_total() {
        let ms = 1_000_000;
        // The reference began joining last (4 ms), the plant had its node last (9 ms), the
        // controller its ports last (12 ms); tick 0 at 20 ms.
        let p = [
            (S + 2 * ms, S + 9 * ms, S + 10 * ms),
            (S + 4 * ms, S + 5 * ms, S + 6 * ms),
            (S + 3 * ms, S + 8 * ms, S + 12 * ms),
        ];
        let u = StartupMs::from_milestones(S, &p, S + 20 * ms);
        assert_eq!(
            (u.spawn, u.node_creation, u.connection, u.handshake, u.total),
            (4.0, 5.0, 3.0, 8.0, 20.0)
        );
        // A milestone passed before the previous one ended adds nothing.
        let early = StartupMs::from_milestones(S, &[(S + 5 * ms, S + 2 * ms, S + ms)], S);
        assert_eq!(
            (
                early.spawn,
                early.node_creation,
                early.connection,
                early.handshake
            ),
            (5.0, 0.0, 0.0, 0.0)
        );
        assert_eq!(early.total, 5.0);
        // Older files have no start-up: zeros.
        let t = assemble(
            &Tally::new(asv_run_folder::record::ControllerLabel::builtin(
                ControllerKind::Pid,
                1,
            )),
            &summary(&[]),
        );
        let mut json: serde_json::Value = serde_json::to_value(&t).expect("serialises");
        json.as_object_mut()
            .expect("an object")
            .remove("startup_ms");
        let old: Timing = serde_json::from_value(json).expect("a file without startup_ms reads");
        assert_eq!(old.startup_ms, StartupMs::default());
    }

    #[test]
    fn a_run_that_ended_at_tick_zero_has_no_rate() {
        let tally = Tally::new(asv_run_folder::record::ControllerLabel::builtin(
            ControllerKind::Pid,
            1,
        ));
        let run = RunSummary {
            lockstep: true,
            complete: true,
            t_end: 5 * S,
            ..summary(&[])
        };
        let t = assemble(&tally, &run);
        assert_eq!((t.mode, t.complete), (Mode::Lockstep, true));
        assert_eq!((t.wall_time_s, t.ticks_per_second), (0.0, 0.0));
    }

    #[test]
    fn the_table_lists_every_latency_and_the_memory() {
        let mut tally = Tally::new(asv_run_folder::record::ControllerLabel::builtin(
            ControllerKind::Pid,
            1,
        ));
        tally.rows = 1000;
        tally.misses = 1;
        tally.hist.wake_lateness = one_to_a_thousand_ns();
        tally.hist.state_to_cmd = one_to_a_thousand_ns();
        let t = assemble(&tally, &summary(&[]));
        let want = "\
realtime run: 1000 ticks in 2.00 s (500 ticks/s), deadline misses 1, skipped ticks 0, lost samples 0, rejected commands 0
latency [µs]          samples  p50  p90  p99  p99.9  max
wake-up lateness         1000  0.5  0.9  1.0    1.0  1.0
loop (state→cmd)         1000  0.5  0.9  1.0    1.0  1.0
  state→controller          0  0.0  0.0  0.0    0.0  0.0
  controller compute        0  0.0  0.0  0.0    0.0  0.0
  command→plant             0  0.0  0.0  0.0    0.0  0.0
peak RSS [KiB]: plant 1, controller 2, reference 3, supervisor 4
CPU [% of a core]: plant 12.3, controller 9.5, reference 0.5, supervisor 3.0
host: steal 12.5 % of CPU time; involuntary context switches: plant 5, controller 6, reference 7, supervisor 8
start-up [ms]: spawn 1.0, node creation 2.0, connection 3.0, handshake 4.0, total 10.0
";
        assert_eq!(timing_table(&t), want);
        // Without wake-up samples (lockstep) there is no wake-up row.
        tally.hist.wake_lateness = Histogram::<u64>::new(3).expect("3 significant digits is valid");
        let lockstep = timing_table(&assemble(&tally, &summary(&[])));
        assert!(!lockstep.contains("wake-up lateness"), "{lockstep}");
        assert_eq!(lockstep.lines().count(), 10);
    }
}
