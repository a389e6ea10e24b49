//! One controller tick: PID and Fuzzy-PID (three Mamdani inferences per axis).

use asv_controller::{ControlInput, Controller, ControllerKind, PaperController};
use asv_testkit::paper;
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn controller_step(c: &mut Criterion) {
    for kind in [ControllerKind::Pid, ControllerKind::FuzzyPid] {
        let mut ctl = PaperController::new(kind, &paper::controller_config());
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
