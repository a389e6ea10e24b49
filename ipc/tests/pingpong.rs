//! Smoke test of the `asv-pingpong` bench: every transport completes a short run, prints
//! one parsable JSON line and leaves no iceoryx2 files behind.

use std::process::Command;

#[test]
fn every_transport_runs_and_prints_one_json_line() {
    for transport in ["iox-block", "iox-spin", "uds"] {
        let prefix = asv_ipc::unique_prefix("asvbenchtest");
        let out = Command::new(env!("CARGO_BIN_EXE_asv-pingpong"))
            .args([
                "--prefix",
                &prefix,
                "--transport",
                transport,
                "--round-trips",
                "300",
                "--warmup",
                "20",
                "--json",
            ])
            .output()
            .expect("run asv-pingpong");
        assert!(
            out.status.success(),
            "{transport}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let stdout = String::from_utf8(out.stdout).expect("utf-8");
        let lines: Vec<_> = stdout.lines().collect();
        assert_eq!(lines.len(), 1, "{stdout}");
        let line = lines[0];
        assert!(line.starts_with('{') && line.ends_with('}'), "{line}");
        for key in [
            &format!("\"transport\":\"{transport}\"") as &str,
            "\"round_trips\":300",
            "\"payload_bytes\":128",
            "\"round_trips_per_s\":",
            "\"p50\":",
            "\"p999\":",
            "\"max\":",
        ] {
            assert!(line.contains(key), "{key} missing in {line}");
        }
        let left = asv_ipc::prefix_files(&prefix).expect("scan");
        assert!(left.is_empty(), "{transport} left {left:?}");
    }
}
