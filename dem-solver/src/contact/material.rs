//! Material parameters of the contact models and the equivalent moduli built from them.

/// A contact model's parameters are out of range. Each variant names the value it refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ContactParamError {
    #[error("shear modulus must be finite and > 0 Pa, got {0:e}")]
    ShearModulus(f64),
    #[error("Young's modulus must be finite and > 0 Pa, got {0:e}")]
    YoungsModulus(f64),
    #[error("Poisson's ratio must lie in (-1, 0.5], got {0}")]
    PoissonRatio(f64),
    #[error("coefficient of restitution must lie in (0, 1], got {0}")]
    Restitution(f64),
    #[error("friction coefficient must be finite and >= 0, got {0}")]
    Friction(f64),
    #[error(
        "JKR surface energy density must be finite and > 0 J/m^2 (0: HertzMindlin), got {0:e}"
    )]
    SurfaceEnergy(f64),
    #[error("cohesion energy density must be finite and >= 0 J/m^3, got {0:e}")]
    CohesionEnergy(f64),
}

/// Isotropic linear-elastic solid, as the paper's Table 3 gives a particle: shear modulus and
/// Poisson's ratio (E = 2 G (1 + nu)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElasticMaterial {
    /// Shear modulus G, Pa (paper's particles: 1e7, Table 3).
    pub shear_modulus_pa: f64,
    /// Poisson's ratio nu, - (paper's particles: 0.25, Table 3).
    pub poisson_ratio: f64,
}

impl ElasticMaterial {
    pub fn from_shear_modulus(
        shear_modulus_pa: f64,
        poisson_ratio: f64,
    ) -> Result<Self, ContactParamError> {
        if !(shear_modulus_pa.is_finite() && shear_modulus_pa > 0.0) {
            return Err(ContactParamError::ShearModulus(shear_modulus_pa));
        }
        if !(poisson_ratio > -1.0 && poisson_ratio <= 0.5) {
            return Err(ContactParamError::PoissonRatio(poisson_ratio));
        }
        Ok(Self {
            shear_modulus_pa,
            poisson_ratio,
        })
    }

    pub fn from_youngs_modulus(
        youngs_modulus_pa: f64,
        poisson_ratio: f64,
    ) -> Result<Self, ContactParamError> {
        if !(youngs_modulus_pa.is_finite() && youngs_modulus_pa > 0.0) {
            return Err(ContactParamError::YoungsModulus(youngs_modulus_pa));
        }
        if !(poisson_ratio > -1.0 && poisson_ratio <= 0.5) {
            return Err(ContactParamError::PoissonRatio(poisson_ratio));
        }
        Self::from_shear_modulus(
            youngs_modulus_pa / (2.0 * (1.0 + poisson_ratio)),
            poisson_ratio,
        )
    }

    /// Young's modulus E = 2 G (1 + nu), Pa.
    pub fn youngs_modulus_pa(&self) -> f64 {
        2.0 * self.shear_modulus_pa * (1.0 + self.poisson_ratio)
    }

    /// (1 - nu^2) / E, 1/Pa: this body's share of 1/E*.
    fn normal_compliance(&self) -> f64 {
        (1.0 - self.poisson_ratio * self.poisson_ratio) / self.youngs_modulus_pa()
    }

    /// (2 - nu) / G, 1/Pa: this body's share of 1/G*.
    fn shear_compliance(&self) -> f64 {
        (2.0 - self.poisson_ratio) / self.shear_modulus_pa
    }
}

/// What a particle touches when it touches a wall or a soil cylinder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WallElasticity {
    /// Infinitely stiff: contributes nothing to 1/E* and 1/G*.
    Rigid,
    /// A wall with its own elastic constants.
    Elastic(ElasticMaterial),
}

impl WallElasticity {
    fn compliances(&self) -> (f64, f64) {
        match self {
            WallElasticity::Rigid => (0.0, 0.0),
            WallElasticity::Elastic(m) => (m.normal_compliance(), m.shear_compliance()),
        }
    }
}

/// Equivalent Young's modulus E*, Pa: 1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2 (paper eq. 5 as
/// corrected in docs/ARCHITECTURE.md, notes on the paper's equations: the paper prints it without Poisson's ratio). `None` is a rigid body.
pub fn effective_youngs_modulus_pa(a: &ElasticMaterial, b: Option<&ElasticMaterial>) -> f64 {
    1.0 / (a.normal_compliance() + b.map_or(0.0, ElasticMaterial::normal_compliance))
}

/// Equivalent shear modulus G*, Pa: 1/G* = (2 - nu1)/G1 + (2 - nu2)/G2 (paper eq. 13 as
/// corrected in docs/ARCHITECTURE.md, notes on the paper's equations). `None` is a rigid body.
pub fn effective_shear_modulus_pa(a: &ElasticMaterial, b: Option<&ElasticMaterial>) -> f64 {
    1.0 / (a.shear_compliance() + b.map_or(0.0, ElasticMaterial::shear_compliance))
}

/// (E*, G*) of a particle against a wall.
pub(crate) fn wall_moduli(particle: &ElasticMaterial, wall: &WallElasticity) -> (f64, f64) {
    let (cn, cs) = wall.compliances();
    (
        1.0 / (particle.normal_compliance() + cn),
        1.0 / (particle.shear_compliance() + cs),
    )
}

/// The factor -2 sqrt(5/6) beta >= 0 of paper eqs. 7 and 11, with beta = ln e / sqrt(ln^2 e +
/// pi^2) from eq. 12. beta is negative for e < 1, so the factor is positive and the dashpot
/// force -factor sqrt(S m*) v opposes the relative velocity. e = 1 gives 0 (no damping).
pub fn damping_ratio_factor(restitution: f64) -> Result<f64, ContactParamError> {
    if !(restitution > 0.0 && restitution <= 1.0) {
        return Err(ContactParamError::Restitution(restitution));
    }
    let ln_e = restitution.ln();
    let beta = ln_e / (ln_e * ln_e + std::f64::consts::PI * std::f64::consts::PI).sqrt();
    Ok(-2.0 * (5.0f64 / 6.0).sqrt() * beta)
}

pub(crate) fn check_friction(friction: f64) -> Result<f64, ContactParamError> {
    if friction.is_finite() && friction >= 0.0 {
        Ok(friction)
    } else {
        Err(ContactParamError::Friction(friction))
    }
}

pub(crate) fn check_modulus(value_pa: f64) -> Result<f64, ContactParamError> {
    if value_pa.is_finite() && value_pa > 0.0 {
        Ok(value_pa)
    } else {
        Err(ContactParamError::YoungsModulus(value_pa))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_particles_have_the_corrected_equivalent_moduli() {
        // Table 3: G = 1e7 Pa, nu = 0.25, so E = 2.5e7 Pa;
        // E* = E / (2 (1 - nu^2)) = 1.3333e7 Pa, G* = G / (2 (2 - nu)) = 2.8571e6 Pa.
        let p = ElasticMaterial::from_shear_modulus(1e7, 0.25).unwrap();
        assert!((p.youngs_modulus_pa() - 2.5e7).abs() < 1e-6);
        let e = effective_youngs_modulus_pa(&p, Some(&p));
        let g = effective_shear_modulus_pa(&p, Some(&p));
        assert!((e / (2.5e7 / 1.875) - 1.0).abs() < 1e-14, "E* = {e}");
        assert!((g / (1e7 / 3.5) - 1.0).abs() < 1e-14, "G* = {g}");
        // Rigid wall: E* = E / (1 - nu^2), G* = G / (2 - nu).
        let (ew, gw) = wall_moduli(&p, &WallElasticity::Rigid);
        assert!((ew / (2.5e7 / 0.9375) - 1.0).abs() < 1e-14);
        assert!((gw / (1e7 / 1.75) - 1.0).abs() < 1e-14);
        // A wall of the particle's own material is the particle pair.
        let (ep, gp) = wall_moduli(&p, &WallElasticity::Elastic(p));
        assert!((ep / e - 1.0).abs() < 1e-14 && (gp / g - 1.0).abs() < 1e-14);
    }

    #[test]
    fn damping_factor_matches_eq_12() {
        // e = 0.55: ln e = -0.597837, beta = -0.186943, -2 sqrt(5/6) beta = 0.341309.
        let f = damping_ratio_factor(0.55).unwrap();
        assert!((f - 0.341_309).abs() < 1e-6, "factor = {f}");
        assert_eq!(damping_ratio_factor(1.0).unwrap(), 0.0);
        assert!(damping_ratio_factor(0.0).is_err());
        assert!(damping_ratio_factor(1.1).is_err());
        assert!(damping_ratio_factor(f64::NAN).is_err());
    }

    #[test]
    fn bad_materials_are_refused() {
        assert_eq!(
            ElasticMaterial::from_shear_modulus(-1.0, 0.25),
            Err(ContactParamError::ShearModulus(-1.0))
        );
        assert_eq!(
            ElasticMaterial::from_shear_modulus(1e7, 0.6),
            Err(ContactParamError::PoissonRatio(0.6))
        );
    }
}
