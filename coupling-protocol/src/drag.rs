//! Drag laws, in the shared crate so that every engine computes drag the same way.
//!
//! All laws are expressed as a linear coefficient K_D (N s/m) with F = K_D (u - v), which is
//! paper eq. 19 with the particle volume folded in:
//! K_D = 3 pi mu d * (C_D Re / 24) [* voidage factor]. Every law is finite as Re -> 0 (the
//! factor C_D Re / 24 tends to 1: Stokes drag).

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
    /// Morsi & Alexander (1972), J. Fluid Mech. 55, 193: C_D = a1 + a2/Re + a3/Re^2 over eight
    /// Reynolds ranges, the paper's Table 1 being two of them. Below Re = 0.1 it is Stokes.
    MorsiAlexander,
    /// Paper eq. 24 (Zhao et al. 2014), the correlation of the paper's validation:
    /// C_D = 24/Re (1 + 0.15 Re^0.681) + 0.407 / (1 + 8710/Re).
    PaperEq24,
    /// Di Felice (1994), Int. J. Multiphase Flow 20, 153: C_D = (0.63 + 4.8/sqrt(Re))^2 with
    /// the voidage correction eps^(-chi), chi = 3.7 - 0.65 exp(-(1.5 - log10 Re)^2 / 2), for
    /// packed or clogged regions. Re uses the superficial slip eps |u - v|.
    DiFelice,
}

/// Morsi-Alexander coefficients (upper Re bound, a1, a2, a3).
const MORSI_ALEXANDER: [(f64, f64, f64, f64); 8] = [
    (0.1, 0.0, 24.0, 0.0),
    (1.0, 3.690, 22.73, 0.0903),
    (10.0, 1.222, 29.1667, -3.8889),
    (100.0, 0.6167, 46.50, -116.67),
    (1000.0, 0.3644, 98.33, -2778.0),
    (5000.0, 0.357, 148.62, -4.75e4),
    (10000.0, 0.46, -490.546, 57.87e4),
    (f64::INFINITY, 0.5191, -1662.5, 5.4167e6),
];

impl DragLaw {
    /// Drag coefficient K_D, N s/m, for a sphere of diameter `d_m` moving at `slip_m_s`
    /// (|u - v|) through a fluid of density `rho_kg_m3` and viscosity `mu_pa_s`, in free
    /// fluid (fluid fraction 1).
    pub fn coefficient(self, d_m: f64, slip_m_s: f64, rho_kg_m3: f64, mu_pa_s: f64) -> f64 {
        self.coefficient_in(d_m, slip_m_s, rho_kg_m3, mu_pa_s, 1.0)
    }

    /// As [`DragLaw::coefficient`], at fluid volume fraction `eps` in (0, 1]. Only
    /// [`DragLaw::DiFelice`] depends on it.
    pub fn coefficient_in(
        self,
        d_m: f64,
        slip_m_s: f64,
        rho_kg_m3: f64,
        mu_pa_s: f64,
        eps: f64,
    ) -> f64 {
        let stokes = 3.0 * core::f64::consts::PI * mu_pa_s * d_m;
        match self {
            DragLaw::DiFelice => {
                let re = eps * rho_kg_m3 * d_m * slip_m_s / mu_pa_s;
                let chi = 3.7 - 0.65 * (-(1.5 - re.max(1e-300).log10()).powi(2) / 2.0).exp();
                // (C_D Re / 24) with C_D = (0.63 + 4.8 / sqrt(Re))^2 is finite at Re = 0:
                // (0.63 sqrt(Re) + 4.8)^2 / 24.
                let cd_re_24 = (0.63 * re.sqrt() + 4.8).powi(2) / 24.0;
                // NOTE: F = 1/8 C_D rho pi d^2 eps^2 |u-v| (u-v) eps^-chi with Re = rho d eps |u-v| / mu
                // gives F = 3 pi mu d (C_D Re / 24) eps^(1-chi) (u - v).
                stokes * cd_re_24 * eps.powf(1.0 - chi)
            }
            _ => stokes * self.re_correction(rho_kg_m3 * d_m * slip_m_s / mu_pa_s),
        }
    }

    /// C_D Re / 24: the factor by which the law exceeds Stokes drag at Reynolds number `re`
    /// (free fluid).
    pub fn re_correction(self, re: f64) -> f64 {
        match self {
            DragLaw::Stokes => 1.0,
            DragLaw::SchillerNaumann => 1.0 + 0.15 * re.powf(0.687),
            DragLaw::MorsiAlexander => {
                let &(_, a1, a2, a3) = MORSI_ALEXANDER
                    .iter()
                    .find(|r| re < r.0)
                    .unwrap_or(&MORSI_ALEXANDER[7]);
                if a3 == 0.0 && a1 == 0.0 {
                    a2 / 24.0
                } else {
                    (a1 * re + a2 + a3 / re) / 24.0
                }
            }
            DragLaw::PaperEq24 => {
                1.0 + 0.15 * re.powf(0.681) + 0.407 * re / (24.0 * (1.0 + 8710.0 / re.max(1e-300)))
            }
            DragLaw::DiFelice => (0.63 * re.sqrt() + 4.8).powi(2) / 24.0,
        }
    }

    /// Drag coefficient C_D at Reynolds number `re` > 0.
    pub fn cd(self, re: f64) -> f64 {
        24.0 * self.re_correction(re) / re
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
    fn every_law_is_finite_at_rest() {
        for law in [
            DragLaw::Stokes,
            DragLaw::SchillerNaumann,
            DragLaw::MorsiAlexander,
            DragLaw::PaperEq24,
            DragLaw::DiFelice,
        ] {
            let k = law.coefficient(20e-6, 0.0, 998.2, 1e-3);
            assert!(k.is_finite() && k > 0.0, "{law:?}: {k}");
        }
        // The point-particle laws reduce to Stokes at Re = 0.
        let s = DragLaw::Stokes.coefficient(20e-6, 0.0, 998.2, 1e-3);
        for law in [
            DragLaw::SchillerNaumann,
            DragLaw::MorsiAlexander,
            DragLaw::PaperEq24,
        ] {
            assert!(
                (law.coefficient(20e-6, 0.0, 998.2, 1e-3) - s).abs() < 1e-12 * s,
                "{law:?}"
            );
        }
    }

    /// The paper's Table 1 is Morsi-Alexander's 1-10 and 10-100 ranges.
    #[test]
    fn morsi_alexander_matches_the_papers_table_1() {
        for re in [2.0, 5.0, 9.0] {
            let table1 = 29.1667 / re - 3.8889 / (re * re) + 1.222;
            assert!(
                (DragLaw::MorsiAlexander.cd(re) - table1).abs() < 1e-12,
                "Re {re}"
            );
        }
        for re in [20.0, 50.0, 99.0] {
            let table1 = 46.5 / re - 116.67 / (re * re) + 0.6167;
            assert!(
                (DragLaw::MorsiAlexander.cd(re) - table1).abs() < 1e-12,
                "Re {re}"
            );
        }
    }

    /// Standard drag curve values (Clift, Grace & Weber 1978, Table 5.2: C_D(1) = 26.5,
    /// C_D(100) = 1.09, C_D(1000) = 0.471) within 5 % for the fitted laws.
    #[test]
    fn fitted_laws_follow_the_standard_drag_curve() {
        for (re, cd) in [(1.0, 26.5), (100.0, 1.09), (1000.0, 0.471)] {
            // Schiller-Naumann is fitted up to Re ~ 800 only (7 % low at 1000).
            let laws: &[DragLaw] = if re < 500.0 {
                &[
                    DragLaw::MorsiAlexander,
                    DragLaw::PaperEq24,
                    DragLaw::SchillerNaumann,
                ]
            } else {
                &[DragLaw::MorsiAlexander, DragLaw::PaperEq24]
            };
            for &law in laws {
                let got = law.cd(re);
                assert!(
                    (got - cd).abs() < 0.05 * cd,
                    "{law:?} at Re {re}: {got} vs {cd}"
                );
            }
        }
    }

    /// Morsi-Alexander is continuous enough at its range boundaries (the fit's own jumps are
    /// below 3 %; a typo in a coefficient would show as a large jump).
    #[test]
    fn morsi_alexander_has_no_large_jumps() {
        for &(bound, ..) in &MORSI_ALEXANDER[..7] {
            let (below, above) = (
                DragLaw::MorsiAlexander.cd(bound * (1.0 - 1e-9)),
                DragLaw::MorsiAlexander.cd(bound * (1.0 + 1e-9)),
            );
            assert!(
                (below - above).abs() < 0.03 * below,
                "at Re {bound}: {below} vs {above}"
            );
        }
    }

    /// Di Felice in a packed region (eps = 0.4) at Re << 1: chi -> 3.7 and C_D Re / 24 -> its
    /// Re = 0 value, so drag rises by eps^(1 - chi) = 0.4^-2.7 = 11.9 over free fluid.
    #[test]
    fn di_felice_rises_in_dense_regions() {
        let free = DragLaw::DiFelice.coefficient_in(20e-6, 1e-5, 998.2, 1e-3, 1.0);
        let packed = DragLaw::DiFelice.coefficient_in(20e-6, 1e-5, 998.2, 1e-3, 0.4);
        assert!(
            (packed / free - 0.4f64.powf(-2.7)).abs() < 0.02 * 11.9,
            "{}",
            packed / free
        );
    }
}
