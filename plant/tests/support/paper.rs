//! The paper's vessel (Tables 4–6, signs as printed), shared by the plant's unit tests,
//! integration tests and benches. Scenario files are the source for runs; this copy only
//! serves tests of the library on its own.

use asv_plant::{AddedMass, Damping, VesselParams};

/// Tables 4–6.
pub fn paper_params() -> VesselParams {
    VesselParams {
        m: 10.0,
        iz: 1.76,
        xg: 0.046,
        added_mass: AddedMass {
            x_udot: -2.0,
            y_vdot: -10.0,
            y_rdot: 0.0,
            n_vdot: 0.0,
            n_rdot: -1.0,
        },
        damping: Damping {
            x_u: -0.72253,
            y_v: -0.88965,
            y_r: -7.25,
            n_v: 0.3130,
            n_r: -1.9,
            x_uu: -1.32742,
            y_vv: -36.47287,
            y_rv: -0.845,
            y_vr: -0.805,
            y_rr: -3.45,
            n_vv: -3.95645,
            n_rv: -0.08,
            n_vr: 0.13,
            n_rr: -0.75,
        },
    }
}
