//! The scenario rules the Python runtime checks (`python/asv_node/limits.py`), generated from
//! the Rust definitions so that the two readers cannot drift apart: a test fails when the
//! committed module differs from [`module`].

use asv_plant::{AddedMass, Damping, VesselParams};

use super::file::{
    default_bumpless, default_deadline_fraction, default_hang_timeout, HANG_TIMEOUT_LIMIT,
};
use super::{MAX_DT, MAX_FILE_BYTES, MIN_DT};

/// The field names of a `[vessel]` table (or one of its sub-tables), as serde writes them.
fn keys<T: serde::Serialize>(value: &T) -> Vec<String> {
    match toml::Value::try_from(value) {
        Ok(toml::Value::Table(t)) => t
            .into_iter()
            .filter(|(_, v)| !v.is_table())
            .map(|(k, _)| k)
            .collect(),
        _ => Vec::new(),
    }
}

/// `("a", "b")` for Python.
fn tuple(names: &[String]) -> String {
    let quoted: Vec<String> = names.iter().map(|n| format!("\"{n}\"")).collect();
    format!("({},)", quoted.join(", "))
}

/// The text of `python/asv_node/limits.py`.
pub fn module() -> String {
    let params = VesselParams {
        m: 1.0,
        iz: 1.0,
        xg: 0.0,
        added_mass: AddedMass {
            x_udot: 0.0,
            y_vdot: 0.0,
            y_rdot: 0.0,
            n_vdot: 0.0,
            n_rdot: 0.0,
        },
        damping: Damping {
            x_u: 0.0,
            y_v: 0.0,
            y_r: 0.0,
            n_v: 0.0,
            n_r: 0.0,
            x_uu: 0.0,
            y_vv: 0.0,
            y_rv: 0.0,
            y_vr: 0.0,
            y_rr: 0.0,
            n_vv: 0.0,
            n_rv: 0.0,
            n_vr: 0.0,
            n_rr: 0.0,
        },
    };
    format!(
        "# Generated from the Rust scenario rules by `asv_node::scenario::python::module`; do not edit.\n\
         \"\"\"The limits, defaults and key names of a scenario file, as `asv_node::scenario` has them.\"\"\"\n\n\
         #: A scenario file may have at most this many bytes.\n\
         MAX_FILE_BYTES = {MAX_FILE_BYTES}\n\
         #: The sampling time's limits, s.\n\
         MIN_DT = {MIN_DT:?}\n\
         MAX_DT = {MAX_DT:?}\n\
         #: Longest `realtime.hang_timeout`, s.\n\
         HANG_TIMEOUT_LIMIT = {HANG_TIMEOUT_LIMIT:?}\n\
         #: Defaults of the keys a file may leave out.\n\
         DEFAULT_COMMAND_DEADLINE = {:?}\n\
         DEFAULT_HANG_TIMEOUT = {:?}\n\
         DEFAULT_BUMPLESS_TIME_CONSTANT = {:?}\n\
         #: The `[vessel]` table's numbers, and those of its `added_mass` and `damping` tables.\n\
         VESSEL_KEYS = {}\n\
         ADDED_MASS_KEYS = {}\n\
         DAMPING_KEYS = {}\n",
        default_deadline_fraction(),
        default_hang_timeout(),
        default_bumpless(),
        tuple(&keys(&params)),
        tuple(&keys(&params.added_mass)),
        tuple(&keys(&params.damping)),
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn python_limits_are_the_generated_module() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../python/asv_node/limits.py");
        let generated = super::module();
        if std::env::var_os("ASV_WRITE_PYTHON_LIMITS").is_some() {
            std::fs::write(path, &generated).expect("writing the module");
        }
        let committed = std::fs::read_to_string(path).unwrap_or_default();
        assert!(
            committed == generated,
            "{path} differs from the Rust scenario rules; regenerate it with \
             ASV_WRITE_PYTHON_LIMITS=1 cargo test -p asv-node python_limits"
        );
    }
}
