//! The columns of `log.csv`, in SPEC §7's order: the one definition the writer, the reader,
//! the report and the tests share, so no one counts fields by hand.

/// One column of `log.csv`. The discriminant is the column's position in a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Column {
    /// Tick `k`.
    Tick,
    /// `t_k = k·dt`, s.
    T,
    /// North position, m.
    X,
    /// East position, m.
    Y,
    /// Heading ψ (unwrapped), rad.
    Psi,
    /// Surge velocity, m/s.
    U,
    /// Sway velocity, m/s.
    V,
    /// Yaw rate, rad/s.
    R,
    /// Reference north position, m.
    XRef,
    /// Reference east position, m.
    YRef,
    /// Reference heading, rad.
    PsiRef,
    /// North error `x_ref − x`, m.
    EX,
    /// East error `y_ref − y`, m.
    EY,
    /// Heading error, wrapped, rad.
    EPsi,
    /// Surge force, N.
    TauX,
    /// Sway force, N.
    TauY,
    /// Yaw moment, N·m.
    TauPsi,
    /// Proportional gain of x.
    KpX,
    /// Integral gain of x.
    KiX,
    /// Derivative gain of x.
    KdX,
    /// Proportional gain of y.
    KpY,
    /// Integral gain of y.
    KiY,
    /// Derivative gain of y.
    KdY,
    /// Proportional gain of ψ.
    KpPsi,
    /// Integral gain of ψ.
    KiPsi,
    /// Derivative gain of ψ.
    KdPsi,
    /// The controller instance that produced the command (`pid#1`); the only text column.
    Controller,
}

use Column::*;

impl Column {
    /// Every column, in the order of a row.
    pub const ALL: [Column; 27] = [
        Tick, T, X, Y, Psi, U, V, R, XRef, YRef, PsiRef, EX, EY, EPsi, TauX, TauY, TauPsi, KpX,
        KiX, KdX, KpY, KiY, KdY, KpPsi, KiPsi, KdPsi, Controller,
    ];
    /// Fields in a row.
    pub const COUNT: usize = Column::ALL.len();
    /// Columns holding a number: all but `controller`, which is last.
    pub const NUMERIC: usize = Column::COUNT - 1;
    /// The pose `η = [x, y, ψ]`.
    pub const ETA: [Column; 3] = [X, Y, Psi];
    /// The velocities `ν = [u, v, r]`.
    pub const NU: [Column; 3] = [U, V, R];
    /// The reference pose `η_ref`.
    pub const ETA_REF: [Column; 3] = [XRef, YRef, PsiRef];
    /// The tracking error `e = η_ref − η`.
    pub const ERROR: [Column; 3] = [EX, EY, EPsi];
    /// The command `τ`.
    pub const TAU: [Column; 3] = [TauX, TauY, TauPsi];
    /// The gains in log order: rows x, y, ψ; within a row Kp, Ki, Kd.
    pub const GAINS: [Column; 9] = [KpX, KiX, KdX, KpY, KiY, KdY, KpPsi, KiPsi, KdPsi];

    /// The column's name in the header.
    pub const fn name(self) -> &'static str {
        match self {
            Tick => "tick",
            T => "t",
            X => "x",
            Y => "y",
            Psi => "psi",
            U => "u",
            V => "v",
            R => "r",
            XRef => "x_ref",
            YRef => "y_ref",
            PsiRef => "psi_ref",
            EX => "e_x",
            EY => "e_y",
            EPsi => "e_psi",
            TauX => "tau_x",
            TauY => "tau_y",
            TauPsi => "tau_psi",
            KpX => "kp_x",
            KiX => "ki_x",
            KdX => "kd_x",
            KpY => "kp_y",
            KiY => "ki_y",
            KdY => "kd_y",
            KpPsi => "kp_psi",
            KiPsi => "ki_psi",
            KdPsi => "kd_psi",
            Controller => "controller",
        }
    }

    /// 0-based position in a row.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The column called `name` in the header.
    pub fn from_name(name: &str) -> Option<Column> {
        Column::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// Length of the header line (without its newline).
const HEADER_LEN: usize = {
    let mut len = Column::COUNT - 1;
    let mut i = 0;
    while i < Column::COUNT {
        len += Column::ALL[i].name().len();
        i += 1;
    }
    len
};

/// The header's bytes: the names joined by commas, assembled at compile time.
const HEADER_BYTES: [u8; HEADER_LEN] = {
    let mut out = [0u8; HEADER_LEN];
    let (mut at, mut i) = (0, 0);
    while i < Column::COUNT {
        if i > 0 {
            out[at] = b',';
            at += 1;
        }
        let name = Column::ALL[i].name().as_bytes();
        let mut j = 0;
        while j < name.len() {
            out[at] = name[j];
            at += 1;
            j += 1;
        }
        i += 1;
    }
    out
};

/// `log.csv`'s header, built from [`Column`]: exactly the line SPEC §7 fixes.
pub const LOG_HEADER: &str = match std::str::from_utf8(&HEADER_BYTES) {
    Ok(s) => s,
    Err(_) => panic!("column names are ASCII"),
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_header_is_the_specs_byte_for_byte() {
        assert_eq!(
            LOG_HEADER,
            "tick,t,x,y,psi,u,v,r,x_ref,y_ref,psi_ref,e_x,e_y,e_psi,tau_x,tau_y,tau_psi,\
             kp_x,ki_x,kd_x,kp_y,ki_y,kd_y,kp_psi,ki_psi,kd_psi,controller"
        );
    }

    #[test]
    fn names_and_positions_agree() {
        for (i, c) in Column::ALL.into_iter().enumerate() {
            assert_eq!(c.index(), i);
            assert_eq!(Column::from_name(c.name()), Some(c));
            assert_eq!(LOG_HEADER.split(',').nth(i), Some(c.name()));
        }
        assert_eq!(Column::from_name("tau_v"), None);
        assert_eq!(Column::Controller.index(), Column::NUMERIC);
    }
}
