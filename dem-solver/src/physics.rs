//! The force models a scene asks for, picked once at start-up. The contact pass is generic over
//! the concrete models, so the inner loop has no dynamic dispatch and a model the scene does
//! not use is not compiled into its loop.

use crate::contact::{
    ContactModel, ContactParamError, ElasticMaterial, HertzMindlin, HertzMindlinJkr,
    LinearWallCohesion, WallElasticity, WithWallCohesion,
};
use cfddem_scene::{MaterialSection, MaterialTable, NormalModel, WallCohesionModel};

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

/// The law of every pair of materials, as LIGGGHTS' per-type-pair matrices: `laws[a * n + b]`
/// for materials a and b (of two particles, or of a particle and a wall), symmetric. With one
/// material it holds one law, the one `from_material` builds.
#[derive(Debug, Clone)]
pub struct LawTable<M> {
    n: usize,
    laws: Vec<M>,
}

impl<M> LawTable<M> {
    /// The table of `n` materials from the law of each pair (a, b), a and b < n.
    pub fn build<E>(n: usize, law: impl Fn(usize, usize) -> Result<M, E>) -> Result<Self, E> {
        let mut laws = Vec::with_capacity(n * n);
        for a in 0..n {
            for b in 0..n {
                laws.push(law(a, b)?);
            }
        }
        Ok(Self { n, laws })
    }

    /// The table of one material.
    pub fn one(law: M) -> Self {
        Self {
            n: 1,
            laws: vec![law],
        }
    }

    /// The law between materials `a` and `b`.
    #[inline(always)]
    pub fn get(&self, a: usize, b: usize) -> &M {
        &self.laws[a * self.n + b]
    }

    /// Every law, for what holds over all of them (the largest reach).
    pub fn iter(&self) -> impl Iterator<Item = &M> {
        self.laws.iter()
    }
}

impl<M: ContactModel> LawTable<M> {
    /// The largest reach of any pair's law at effective radius `r_star_m`, m.
    pub fn max_reach_m(&self, r_star_m: f64) -> f64 {
        self.laws
            .iter()
            .map(|m| m.reach_m(r_star_m))
            .fold(0.0, f64::max)
    }
}

/// The particle-particle laws of every pair of materials: one normal law for all of them.
#[derive(Debug, Clone)]
pub enum ParticleLaws {
    Hertz(LawTable<HertzMindlin>),
    Jkr(LawTable<HertzMindlinJkr>),
}

/// The particle-wall laws of every (particle material, wall material) pair.
#[derive(Debug, Clone)]
pub enum WallLaws {
    Hertz(LawTable<HertzMindlin>),
    Cohesive(LawTable<WithWallCohesion<HertzMindlin>>),
}

/// The elastic constants of material `i`.
fn elastic(t: &MaterialTable, i: usize) -> Result<ElasticMaterial, ContactParamError> {
    let s = t.solid(i);
    ElasticMaterial::from_shear_modulus(s.shear_modulus_pa, s.poisson_ratio)
}

impl ParticleLaws {
    /// Between particles of materials a and b: E* and G* of the two (paper eqs. 5 and 13 as
    /// corrected in docs/ARCHITECTURE.md), the pair's restitution, friction and surface energy.
    pub fn from_table(t: &MaterialTable) -> Result<Self, ContactParamError> {
        let n = t.len();
        Ok(match t.normal_model() {
            NormalModel::Jkr => ParticleLaws::Jkr(LawTable::build(n, |a, b| {
                let v = t.pair(a, b);
                HertzMindlinJkr::between_particles(
                    &elastic(t, a)?,
                    &elastic(t, b)?,
                    v.restitution,
                    v.friction,
                    v.surface_energy_j_m2,
                )
            })?),
            NormalModel::Hertz => ParticleLaws::Hertz(LawTable::build(n, |a, b| {
                let v = t.pair(a, b);
                HertzMindlin::between_particles(
                    &elastic(t, a)?,
                    &elastic(t, b)?,
                    v.restitution,
                    v.friction,
                )
            })?),
        })
    }

    /// Largest gap across which an attached pair of any materials still interacts, m.
    pub fn max_reach_m(&self, r_star_m: f64) -> f64 {
        match self {
            ParticleLaws::Hertz(t) => t.max_reach_m(r_star_m),
            ParticleLaws::Jkr(t) => t.max_reach_m(r_star_m),
        }
    }
}

impl WallLaws {
    /// A particle of material a against a wall of material b: the default material's walls
    /// (b = 0) are rigid, as before materials could be named; a named material's are elastic
    /// with its G and nu. The pair's restitution, friction and wall cohesion.
    pub fn from_table(t: &MaterialTable) -> Result<Self, ContactParamError> {
        let n = t.len();
        let hertz = |a: usize, b: usize| -> Result<HertzMindlin, ContactParamError> {
            let wall = match b {
                0 => WallElasticity::Rigid,
                b => WallElasticity::Elastic(elastic(t, b)?),
            };
            let v = t.pair(a, b);
            HertzMindlin::against_wall(&elastic(t, a)?, &wall, v.restitution, v.friction)
        };
        Ok(match t.wall_cohesion_model() {
            WallCohesionModel::Linear => WallLaws::Cohesive(LawTable::build(n, |a, b| {
                Ok(WithWallCohesion::new(
                    hertz(a, b)?,
                    LinearWallCohesion::new(t.pair(a, b).wall_cohesion_j_m3)?,
                ))
            })?),
            WallCohesionModel::None => WallLaws::Hertz(LawTable::build(n, hertz)?),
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
