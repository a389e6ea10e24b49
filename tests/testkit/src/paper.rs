//! The paper's vessel and controller settings, as the shipped `config/circular.toml` gives
//! them (Tables 4–7 and the documented choices beside them). Read from that one file, so a
//! test or bench cannot keep a hand-written copy that drifts from what runs use.

use std::path::Path;
use std::sync::OnceLock;

use asv_controller::ControllerConfig;
use asv_node::scenario::Scenario;
use asv_plant::VesselModel;

/// The file, embedded: a test's working folder is its package's, not the repository root.
const CIRCULAR: &str = include_str!("../../../config/circular.toml");

/// The circular scenario of the paper (§IV.2.1), parsed once per test binary.
pub fn scenario() -> &'static Scenario {
    static PARSED: OnceLock<Scenario> = OnceLock::new();
    PARSED.get_or_init(|| {
        Scenario::parse(Path::new("config/circular.toml"), CIRCULAR)
            .unwrap_or_else(|e| panic!("the shipped scenario parses: {e}"))
    })
}

/// Both controllers' settings: Table 7's gains K₀, the fuzzy scales and rule bases, the
/// actuator limits and the sampling time.
pub fn controller_config() -> ControllerConfig {
    scenario().controller
}

/// The paper's vessel (Tables 4–6, signs as printed).
pub fn vessel_model() -> VesselModel {
    scenario().model().clone()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The settings are the shipped file's, Table 7's gains among them, not a copy.
    #[test]
    fn the_settings_are_the_circular_scenarios() {
        let c = controller_config();
        assert_eq!(scenario().name, "circular");
        assert_eq!(c.gains.kp, [100.0, 100.0, 1.0]);
        assert_eq!(c.gains.ki, [0.0, 0.0, 1.0]);
        assert_eq!(c.gains.kd, [100.0, 100.0, 1.0]);
        assert_eq!(c.pid.dt, 0.01);
        assert_eq!(c.fuzzy.kp_scale, [50.0, 50.0, 4.0]);
        assert_eq!(vessel_model().params().m, 10.0);
    }
}
