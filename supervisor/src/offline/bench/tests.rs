//! The report's table and JSON, the medians, the start-up goal and the ping-pong line.

use super::baselines::{PingPongJson, PingPongRtt};
use super::startup::startup_ratio;
use super::*;
use asv_run_folder::timing_json::LatencyStats;

fn stats(p50: f64) -> LatencyStats {
    LatencyStats {
        samples: 1000,
        p50,
        p90: p50 * 1.5,
        p99: p50 * 4.0,
        p999: p50 * 9.0,
        max: p50 * 30.1,
    }
}

fn report() -> BenchReport {
    BenchReport {
        machine: "Test CPU, 2 cores, Linux 6.1".into(),
        policy: "SCHED_OTHER".into(),
        period_us: 10_000.0,
        rows: vec![
            BenchRow {
                name: "loop realtime: state→cmd".into(),
                latency: stats(0.1 + 0.2),
                rate_per_s: Some(99.97),
            },
            BenchRow {
                name: "cyclictest -i 10000: wake-up latency".into(),
                latency: LatencyStats::default(),
                rate_per_s: None,
            },
        ],
        ratios: vec![BenchRatio {
            name: "loop / ping-pong".into(),
            ratio: 1.0 / 3.0,
            goal: "≤ 2".into(),
            met: true,
        }],
        notes: vec!["cyclictest is not installed".into()],
        controllers: vec![ControllerRow {
            controller: "pid_controller.py".into(),
            state_to_command: stats(400.0),
            compute: stats(25.0),
            deadline_misses: 2,
            ticks: 3000,
            controller_cpu_percent: 4.5,
            lockstep_ticks_per_s: 21_000.0,
        }],
        host: asv_run_folder::timing_json::HostNoise {
            steal_percent: 3.25,
            involuntary_context_switches: asv_run_folder::timing_json::ContextSwitches {
                plant: 1,
                controller: 2,
                reference: 3,
                supervisor: 4,
            },
        },
    }
}

#[test]
fn the_table_header_says_the_machine_the_policy_and_the_host_noise() {
    let t = table(&report());
    let head: Vec<&str> = t.lines().take(3).collect();
    assert_eq!(
        head,
        [
            "Test CPU, 2 cores, Linux 6.1",
            "policy: SCHED_OTHER, period 10000 µs",
            "host: steal 3.2 % of CPU time over the bench; realtime loop involuntary context switches: plant 1, controller 2, reference 3, supervisor 4",
        ]
    );
}

#[test]
fn the_controller_comparison_is_a_section_of_the_table() {
    let t = table(&report());
    let line = t
        .lines()
        .find(|l| l.starts_with("pid_controller.py"))
        .expect("the controller's row");
    let cells: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(
        cells,
        [
            "pid_controller.py",
            "400.0",
            "1600.0",
            "3600.0",
            "25.0",
            "2",
            "3000",
            "4.5",
            "21000"
        ]
    );
    let mut r = report();
    r.controllers.clear();
    assert!(!table(&r).contains("controller [µs]"));
}

#[test]
fn the_bench_report_reads_back_as_written() {
    let r = report();
    let text = serde_json::to_string_pretty(&r).expect("serialising");
    let back: BenchReport = serde_json::from_str(&text).expect("reading back");
    assert_eq!(back, r);
    assert!(text.contains("\"p50\": 0.30000000000000004"), "{text}");
}

#[test]
fn a_ratio_against_a_zero_baseline_reads_back_as_nan() {
    let mut r = report();
    r.ratios[0] = ratio("x / zero", 1.0, 0.0, "< 1", |v| v < 1.0);
    let text = serde_json::to_string(&r).expect("serialising");
    assert!(text.contains("\"ratio\":null"), "{text}");
    let back: BenchReport = serde_json::from_str(&text).expect("reading back");
    assert!(back.ratios[0].ratio.is_nan());
    assert_eq!(serde_json::to_string(&back).expect("serialising"), text);
}

#[test]
fn medians_and_the_start_up_goal() {
    assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
    assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
    assert!(median(&[]).is_nan());
    assert_eq!(startup_ratio(&[]), None);
    let mut runs: Vec<f64> = (1..=20).map(|i| 30.0 + i as f64).collect();
    runs.reverse();
    // The middle two of 31..=50 ms are 40 and 41.
    let r = startup_ratio(&runs).expect("20 runs");
    assert_eq!(
        r,
        BenchRatio {
            name: "start-up to tick 0, median of 20 runs, ms / 50".into(),
            ratio: 40.5 / 50.0,
            goal: "≤ 1".into(),
            met: true,
        }
    );
    runs.push(400.0);
    runs.push(400.0);
    runs.push(400.0);
    assert_eq!(startup_ratio(&runs).map(|r| r.ratio), Some(42.0 / 50.0));
    let slow = startup_ratio(&[60.0, 70.0, 55.0]).expect("3 runs");
    assert_eq!((slow.ratio, slow.met), (60.0 / 50.0, false));
}

#[test]
fn the_ping_pong_line_reads_back_as_written() {
    let j = PingPongJson {
        round_trips_per_s: 81234.5,
        rtt_us: PingPongRtt {
            p50: 11.264,
            p90: 12.031,
            p99: 20.479,
            p999: 41.215,
            max: 98.303,
        },
        round_trips: 100_000,
    };
    let text = serde_json::to_string(&j).expect("serialising");
    let back: PingPongJson = serde_json::from_str(&text).expect("reading back");
    assert_eq!(back, j);
    // The line asv-pingpong prints, with the keys the bench does not use.
    let line = "{\"transport\":\"uds\",\"round_trips\":100000,\"warmup\":1000,\
                \"payload_bytes\":64,\"elapsed_s\":1.231000,\"round_trips_per_s\":81234.5,\
                \"rtt_us\":{\"p50\":11.264,\"p90\":12.031,\"p99\":20.479,\"p999\":41.215,\
                \"max\":98.303}}";
    let printed: PingPongJson = serde_json::from_str(line).expect("asv-pingpong's line");
    assert_eq!(printed, j);
}
