//! Drag laws, in the shared crate so that every engine computes drag the same way.
//!
//! All laws are expressed as a linear coefficient K_D (N s/m) with F = K_D (u - v), which is
//! seed eq. 19 with the particle volume folded in:
//! K_D = 3 pi mu d * (C_D Re / 24). For Stokes drag C_D Re / 24 = 1, so K_D = 3 pi mu d,
//! finite as Re -> 0.

use serde::{Deserialize, Serialize};

/// Drag law chosen in the scene (`coupling.drag_law`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DragLaw {
    /// Stokes drag, C_D = 24 / Re: exact for Re << 1 (Stokes 1851).
    #[default]
    Stokes,
    /// Schiller-Naumann (1933): C_D = 24/Re (1 + 0.15 Re^0.687), Re < 1000.
    SchillerNaumann,
}

impl DragLaw {
    /// Drag coefficient K_D, N s/m, for a sphere of diameter `d_m` moving at `slip_m_s`
    /// (|u - v|) through a fluid of density `rho_kg_m3` and viscosity `mu_pa_s`.
    pub fn coefficient(self, d_m: f64, slip_m_s: f64, rho_kg_m3: f64, mu_pa_s: f64) -> f64 {
        let stokes = 3.0 * core::f64::consts::PI * mu_pa_s * d_m;
        let re = rho_kg_m3 * d_m * slip_m_s / mu_pa_s;
        stokes * self.re_correction(re)
    }

    /// C_D Re / 24: the factor by which the law exceeds Stokes drag at Reynolds number `re`.
    pub fn re_correction(self, re: f64) -> f64 {
        match self {
            DragLaw::Stokes => 1.0,
            DragLaw::SchillerNaumann => 1.0 + 0.15 * re.powf(0.687),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stokes_coefficient_is_three_pi_mu_d() {
        let k = DragLaw::Stokes.coefficient(20e-6, 1e-3, 998.2, 1e-3);
        assert!((k - 3.0 * core::f64::consts::PI * 1e-3 * 20e-6).abs() < 1e-20);
    }

    #[test]
    fn schiller_naumann_tends_to_stokes_and_is_finite_at_rest() {
        let s = DragLaw::Stokes.coefficient(20e-6, 0.0, 998.2, 1e-3);
        let sn = DragLaw::SchillerNaumann.coefficient(20e-6, 0.0, 998.2, 1e-3);
        assert_eq!(s, sn);
        // At Re = 1 the correction is 1.15 (Clift, Grace & Weber, Table 5.1 form).
        assert!((DragLaw::SchillerNaumann.re_correction(1.0) - 1.15).abs() < 1e-12);
    }
}
