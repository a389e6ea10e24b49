//! The Python package's payloads (`python/asv_node/samples.py`, generated from the Rust types)
//! have the Rust layout under CPython's ctypes: the package's own test, run with `python3`.
//! A machine without `python3` fails this test with that said, rather than skipping it.

use std::path::Path;
use std::process::Command;

#[test]
fn the_python_payloads_have_the_rust_layout() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../python/tests/test_layout.py");
    let python = std::env::var_os("PYTHON").unwrap_or_else(|| "python3".into());
    let o = Command::new(&python)
        .arg(&script)
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "{}: cannot run {:?} ({e}): the Python package's tests need Python 3 \
             (install python3, or name an interpreter in PYTHON)",
                script.display(),
                python
            )
        });
    assert!(
        o.status.success(),
        "{}: {}{}",
        script.display(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&o.stdout), "python layout: ok\n");
}
