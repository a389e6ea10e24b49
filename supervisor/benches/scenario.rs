//! The whole 100 s scenario (10,000 ticks) in process, for both controllers (issue 2's
//! targets: ≤ 10 ms with PID, ≤ 50 ms with Fuzzy-PID), and the cost of writing its log.

use std::path::Path;

use asv::sim::{simulate, SimOptions};
use asv_controller::ControllerKind;
use asv_node::scenario::Scenario;
use asv_run_folder::record::write_log;
use criterion::{criterion_group, criterion_main, Criterion};

fn scenario(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../config/{name}.toml"));
    Scenario::load(&path).expect("shipped scenario is valid")
}

fn whole_scenario(c: &mut Criterion) {
    let mut g = c.benchmark_group("scenario_10000_ticks");
    g.sample_size(30);
    for name in ["circular", "lemniscate"] {
        let s = scenario(name);
        for kind in [ControllerKind::Pid, ControllerKind::FuzzyPid] {
            g.bench_function(format!("{name}/{kind}"), |b| {
                b.iter(|| simulate(&s, &SimOptions::single(kind)))
            });
        }
    }
    g.finish();
    let s = scenario("circular");
    let records = simulate(&s, &SimOptions::single(ControllerKind::Pid));
    c.bench_function("write_log_csv_10000_rows", |b| {
        let mut buf = Vec::with_capacity(4 << 20);
        b.iter(|| {
            buf.clear();
            write_log(&mut buf, &records).expect("writing to memory cannot fail");
            buf.len()
        })
    });
}

criterion_group!(benches, whole_scenario);
criterion_main!(benches);
