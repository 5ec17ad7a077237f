//! The force models a scene asks for, picked once at start-up. The contact pass is generic over
//! the concrete models, so the inner loop has no dynamic dispatch and a model the scene does
//! not use is not compiled into its loop.

use crate::contact::{
    ContactModel, ContactParamError, ElasticMaterial, HertzMindlin, HertzMindlinJkr,
    LinearWallCohesion, WallElasticity, WithWallCohesion,
};
use cfddem_scene::{MaterialSection, NormalModel, WallCohesionModel};

/// Particle-particle contact law.
#[derive(Debug, Clone, Copy)]
pub enum ParticleLaw {
    /// Hertz-Mindlin (no slip), paper eqs. 5-13.
    Hertz(HertzMindlin),
    /// Hertz-Mindlin with JKR cohesion, paper eqs. 3-4 (`normal_model = "jkr"`).
    Jkr(HertzMindlinJkr),
}

/// Particle-wall contact law (walls are rigid).
#[derive(Debug, Clone, Copy)]
pub enum WallLaw {
    Hertz(HertzMindlin),
    /// Hertz-Mindlin plus the linear cohesion of paper eq. 14 (`wall_cohesion_model = "linear"`).
    Cohesive(WithWallCohesion<HertzMindlin>),
}

impl ParticleLaw {
    pub fn from_material(m: &MaterialSection) -> Result<Self, ContactParamError> {
        let p = ElasticMaterial::from_shear_modulus(m.shear_modulus_pa, m.poisson_ratio)?;
        Ok(match m.normal_model() {
            NormalModel::Jkr => ParticleLaw::Jkr(HertzMindlinJkr::between_particles(
                &p,
                &p,
                m.restitution,
                m.friction,
                m.surface_energy_j_m2,
            )?),
            NormalModel::Hertz => ParticleLaw::Hertz(HertzMindlin::between_particles(
                &p,
                &p,
                m.restitution,
                m.friction,
            )?),
        })
    }

    /// Largest gap across which an attached pair still interacts, m.
    pub fn reach_m(&self, r_star_m: f64) -> f64 {
        match self {
            ParticleLaw::Hertz(m) => m.reach_m(r_star_m),
            ParticleLaw::Jkr(m) => m.reach_m(r_star_m),
        }
    }
}

impl WallLaw {
    /// Largest gap across which an attached particle still feels the wall, m.
    pub fn reach_m(&self, r_m: f64) -> f64 {
        match self {
            WallLaw::Hertz(m) => m.reach_m(r_m),
            WallLaw::Cohesive(m) => m.reach_m(r_m),
        }
    }

    pub fn from_material(m: &MaterialSection) -> Result<Self, ContactParamError> {
        let p = ElasticMaterial::from_shear_modulus(m.shear_modulus_pa, m.poisson_ratio)?;
        let hertz =
            HertzMindlin::against_wall(&p, &WallElasticity::Rigid, m.restitution, m.friction)?;
        Ok(match m.wall_cohesion_model() {
            WallCohesionModel::Linear => WallLaw::Cohesive(WithWallCohesion::new(
                hertz,
                LinearWallCohesion::new(m.wall_cohesion_j_m3)?,
            )),
            WallCohesionModel::None => WallLaw::Hertz(hertz),
        })
    }
}

/// Rayleigh time step of a sphere, s: T_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766)
/// (Ning & Thornton's fit of the Rayleigh-wave speed, as quoted by EDEM).
pub fn rayleigh_time_step_s(
    radius_m: f64,
    density_kg_m3: f64,
    shear_modulus_pa: f64,
    poisson_ratio: f64,
) -> f64 {
    core::f64::consts::PI * radius_m * (density_kg_m3 / shear_modulus_pa).sqrt()
        / (0.1631 * poisson_ratio + 0.8766)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper: dt_dem = 1e-7 s "is 18% of the Rayleigh time step" for its particles.
    #[test]
    fn paper_time_step_is_18_percent_of_rayleigh() {
        let t = rayleigh_time_step_s(10e-6, 2600.0, 1e7, 0.25);
        assert!(((1e-7 / t) * 100.0 - 18.1).abs() < 0.05, "{}", 1e-7 / t);
    }
}
