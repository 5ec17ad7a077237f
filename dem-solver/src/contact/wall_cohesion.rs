//! Linear cohesion between a particle and a wall or soil cylinder (paper eq. 14), added on top of
//! a repulsive contact model.

use super::{
    ContactForce, ContactModel, ContactParamError, ContactState, HertzMindlin, PairGeometry,
};

/// Paper eq. 14, F = K A: an attractive normal force proportional to the contact area, EDEM's
/// "Linear Cohesion".
///
/// NOTE (reading of eq. 14): K is the cohesion energy density, J/m^3 (= N/m^2: a stress), and A
/// the contact area pi a^2 with the *Hertz* contact radius a = sqrt(R* delta), so
/// F = K pi R* delta: linear in the overlap (hence "linear" cohesion), zero out of contact.
/// (The geometric intersection of an undeformed sphere with a plane would give about twice that
/// area, pi (2 r delta); EDEM and the Hertz solution use the contact patch, so do we.) For a wall,
/// R* = r.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearWallCohesion {
    /// pi K, N/m^2: F = pi K R* delta.
    pi_k: f64,
    /// Cohesion energy density K, J/m^3.
    energy_density_j_m3: f64,
}

impl LinearWallCohesion {
    /// `energy_density_j_m3`: K of paper eq. 14, J/m^3, >= 0.
    pub fn new(energy_density_j_m3: f64) -> Result<Self, ContactParamError> {
        if !(energy_density_j_m3.is_finite() && energy_density_j_m3 >= 0.0) {
            return Err(ContactParamError::CohesionEnergy(energy_density_j_m3));
        }
        Ok(Self {
            pi_k: std::f64::consts::PI * energy_density_j_m3,
            energy_density_j_m3,
        })
    }

    /// K, J/m^3.
    pub fn energy_density_j_m3(&self) -> f64 {
        self.energy_density_j_m3
    }

    /// Magnitude of the attraction K pi R* delta, N (0 for delta <= 0).
    #[inline(always)]
    pub fn attraction_n(&self, overlap_m: f64, r_star_m: f64) -> f64 {
        self.pi_k * r_star_m * overlap_m.max(0.0)
    }
}

/// A contact model with [`LinearWallCohesion`] added along the normal. The inner model decides
/// whether the pair is in contact and computes everything else; the Coulomb cap of its
/// tangential part keeps using its own elastic normal force (cohesion adds no friction and
/// takes none away).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WithWallCohesion<M> {
    pub contact: M,
    pub cohesion: LinearWallCohesion,
}

/// Particle-wall and particle-cylinder contacts of the paper: Hertz-Mindlin + linear cohesion.
pub type HertzMindlinWallCohesion = WithWallCohesion<HertzMindlin>;

impl<M> WithWallCohesion<M> {
    pub fn new(contact: M, cohesion: LinearWallCohesion) -> Self {
        Self { contact, cohesion }
    }
}

impl<M: ContactModel> ContactModel for WithWallCohesion<M> {
    const COHESIVE: bool = true;

    #[inline]
    fn force(
        &self,
        pair: &PairGeometry,
        state: &mut ContactState,
        dt_s: f64,
    ) -> Option<ContactForce> {
        let mut f = self.contact.force(pair, state, dt_s)?;
        let attraction = self.cohesion.attraction_n(pair.overlap_m, pair.r_star_m); // paper eq. 14
        f.normal_n -= attraction;
        f.force_n -= pair.normal * attraction;
        Some(f)
    }

    #[inline]
    fn reach_m(&self, r_star_m: f64) -> f64 {
        self.contact.reach_m(r_star_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::{ElasticMaterial, WallElasticity};
    use std::f64::consts::PI;

    fn model(k: f64) -> HertzMindlinWallCohesion {
        let p = ElasticMaterial::from_shear_modulus(1e7, 0.25).unwrap();
        let hm = HertzMindlin::against_wall(&p, &WallElasticity::Rigid, 0.55, 0.8).unwrap();
        WithWallCohesion::new(hm, LinearWallCohesion::new(k).unwrap())
    }

    fn at(overlap_m: f64) -> PairGeometry {
        PairGeometry {
            overlap_m,
            normal: nalgebra::Vector3::y(),
            rel_velocity_m_s: nalgebra::Vector3::zeros(),
            r_star_m: 1e-5,
            m_star_kg: 1.089e-11,
        }
    }

    #[test]
    fn cohesion_is_k_times_the_hertz_contact_area() {
        // F = K pi a^2 = K pi R* delta subtracted from Hertz, along the normal.
        let k = 1e4;
        let m = model(k);
        let delta = 1e-8;
        let mut s = ContactState::default();
        let f = m.force(&at(delta), &mut s, 1e-7).unwrap();
        let hertz = m.contact.elastic_normal_force_n(delta, 1e-5);
        let expected = hertz - k * PI * 1e-5 * delta;
        assert!(
            (f.normal_n / expected - 1.0).abs() < 1e-13,
            "{:e} vs {expected:e}",
            f.normal_n
        );
        assert_eq!(f.force_n, nalgebra::Vector3::new(0.0, f.normal_n, 0.0));
        // Out of contact: nothing (cohesion acts only in contact), reach is Hertz's.
        assert!(m.force(&at(0.0), &mut s, 1e-7).is_none());
        assert_eq!(m.reach_m(1e-5), 0.0);
    }

    #[test]
    fn static_equilibrium_overlap_is_analytic() {
        // 4/3 E* sqrt(R*) delta^{3/2} = K pi R* delta  =>  delta_eq = (3 pi K sqrt(R*) / (4 E*))^2.
        let k = 1e5;
        let m = model(k);
        let e_star = m.contact.e_star_pa();
        let r: f64 = 1e-5;
        let d_eq = (3.0 * PI * k * r.sqrt() / (4.0 * e_star)).powi(2);
        let mut s = ContactState::default();
        let f = m.force(&at(d_eq), &mut s, 1e-7).unwrap();
        assert!(
            f.normal_n.abs() < 1e-12 * k * PI * r * d_eq,
            "net force at delta_eq = {:e}",
            f.normal_n
        );
        assert!(m.force(&at(0.5 * d_eq), &mut s, 1e-7).unwrap().normal_n < 0.0);
        assert!(m.force(&at(2.0 * d_eq), &mut s, 1e-7).unwrap().normal_n > 0.0);
    }

    #[test]
    fn negative_cohesion_is_refused() {
        assert_eq!(
            LinearWallCohesion::new(-1.0),
            Err(ContactParamError::CohesionEnergy(-1.0))
        );
    }
}
