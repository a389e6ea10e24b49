//! One controller tick: PID and Fuzzy-PID (three Mamdani inferences per axis).

use asv_controller::{
    ControlInput, Controller, ControllerConfig, ControllerKind, FuzzyConfig, Gains,
    PaperController, PidConfig, RuleBases,
};
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn config() -> ControllerConfig {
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
            error_scale: [0.5; 3],
            error_rate_scale: [0.5; 3],
            kp_scale: [50.0, 50.0, 4.0],
            ki_scale: [2.0; 3],
            kd_scale: [50.0, 50.0, 2.0],
            rules: RuleBases::default(),
        },
    }
}

fn controller_step(c: &mut Criterion) {
    for kind in [ControllerKind::Pid, ControllerKind::FuzzyPid] {
        let mut ctl = PaperController::new(kind, &config());
        let mut k = 0u64;
        c.bench_function(&format!("controller_step/{kind}"), |b| {
            b.iter(|| {
                k += 1;
                let t = (k % 10_000) as f64 * 0.01;
                let r = [t.sin(), t.cos(), 0.3 * t];
                let x = [0.9 * t.sin(), 1.1 * t.cos(), 0.29 * t];
                ctl.step(black_box(&ControlInput {
                    k,
                    dt: 0.01,
                    eta: x,
                    eta_ref: r,
                    ..Default::default()
                }))
            })
        });
    }
}

criterion_group!(benches, controller_step);
criterion_main!(benches);
