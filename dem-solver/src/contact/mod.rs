//! Contact force models between two spheres, or a sphere and a wall (a wall is a sphere of
//! infinite radius and mass: r* = r, m* = m). Each model is one type behind [`ContactModel`];
//! the scene picks the combination once, so the inner loop has no dynamic dispatch.
//!
//! Sign conventions (used by every model):
//! - `overlap_m` is delta_n = r_i + r_j - |x_i - x_j|: positive in contact, negative for a gap.
//! - `normal` is the unit vector from j to i.
//! - `rel_velocity_m_s` is the velocity of i relative to j at the contact point (translation
//!   and rotation): v_i - v_j + (w_i x (-r_i n)) - (w_j x (r_j n)).
//! - The returned force acts on i; j receives its negative (Newton's third law). Its
//!   tangential part acts at the contact point: the torque on i is (-r_i n) x `force_n`, on j
//!   (r_j n) x (-`force_n`) (the normal part gives no torque).
//!
//! Models (one file each; LIGGGHTS-style composition, EDEM's names):
//! - [`HertzMindlin`] (`hertz_mindlin.rs`): Hertz normal spring, Tsuji-type dashpot, Mindlin
//!   no-slip tangential spring with Coulomb cap (paper eqs. 7-13). Particle-particle without
//!   adhesion, and the base of the wall contact.
//! - [`HertzMindlinJkr`] (`jkr.rs`): the same with the JKR normal law of paper eqs. 3-4 as
//!   printed (work of adhesion 2 gamma; pull-off 3 pi gamma R*), with hysteresis.
//! - [`WithWallCohesion`] / [`LinearWallCohesion`] (`wall_cohesion.rs`): paper eq. 14, F = K A,
//!   on top of any model; [`HertzMindlinWallCohesion`] is the paper's particle-wall contact.
//! - [`MindlinTangential`] (`tangential.rs`): the tangential part all of them share.
//!
//! Choices made here, each argued in a `NOTE` where it is implemented:
//! - the net normal force (spring + dashpot) is not clipped at zero, so the input restitution
//!   is reproduced (clipping turns e = 0.55 into 0.59) - `hertz_mindlin.rs`;
//! - the Coulomb cap multiplies the elastic repulsive normal force (Hertz force, or the
//!   repulsive term of JKR), never the dashpot - `tangential.rs`;
//! - the JKR contact radius is solved in closed form, one cube root per call - `jkr.rs`;
//! - the cohesion area is the Hertz contact patch pi R* delta - `wall_cohesion.rs`.
//!
//! Hot loop: no allocation, no dynamic dispatch, `#[inline]` force functions, nalgebra's
//! `Vector3<f64>` (a plain `[f64; 3]` in memory; `dot`, `cross` and the component-wise
//! operations sum in the order the hand-written formulas did, so the bits are those).
//! Measured (release, a 2-core Xeon VM, 4096 independent contacts): 13-22 ns per
//! Hertz-Mindlin call and 45-60 ns per JKR call, depending on load (`contact_force_call_cost`,
//! an ignored test: `cargo test --release -p dem-solver contact -- --ignored --nocapture`).

use nalgebra::Vector3;

/// Geometry and kinematics of one pair at the current step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairGeometry {
    /// Normal overlap delta_n, m (negative: gap).
    pub overlap_m: f64,
    /// Unit normal from j to i.
    pub normal: Vector3<f64>,
    /// Velocity of i relative to j at the contact point, m/s.
    pub rel_velocity_m_s: Vector3<f64>,
    /// Effective radius R* = (1/R_i + 1/R_j)^-1, m (paper eq. 6).
    pub r_star_m: f64,
    /// Effective mass m* = (1/m_i + 1/m_j)^-1, kg.
    pub m_star_kg: f64,
}

/// What a contact remembers between steps.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ContactState {
    /// Tangential spring displacement delta_t, m, kept in the tangent plane.
    pub tangential_overlap_m: Vector3<f64>,
    /// JKR: the contact formed and has not yet broken off (the hysteresis of paper eqs. 3-4).
    pub attached: bool,
}

/// Force of one contact on particle i.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactForce {
    /// Total force on i, N.
    pub force_n: Vector3<f64>,
    /// Normal component along `normal` (positive: repulsive), N.
    pub normal_n: f64,
}

pub trait ContactModel {
    /// Whether the law is cohesive (JKR, paper eqs. 3-4; the linear wall cohesion, paper
    /// eq. 14): its evaluations are counted as cohesion evaluations in the run's cost
    /// breakdown, which a scene without cohesion must show at zero.
    const COHESIVE: bool = false;

    /// Force on i for this step, updating the contact's state, or `None` when the pair is not
    /// (or no longer) in contact, in which case the caller drops the state.
    fn force(
        &self,
        pair: &PairGeometry,
        state: &mut ContactState,
        dt_s: f64,
    ) -> Option<ContactForce>;

    /// Largest gap (as a positive distance, m) at which the model can still act on a pair with
    /// effective radius `r_star_m` once attached. Neighbour lists must reach at least this far.
    fn reach_m(&self, r_star_m: f64) -> f64;
}

mod hertz_mindlin;
mod jkr;
mod material;
mod tangential;
mod wall_cohesion;

pub use hertz_mindlin::HertzMindlin;
pub use jkr::HertzMindlinJkr;
pub use material::{
    damping_ratio_factor, effective_shear_modulus_pa, effective_youngs_modulus_pa,
    ContactParamError, ElasticMaterial, WallElasticity,
};
pub use tangential::MindlinTangential;
pub use wall_cohesion::{HertzMindlinWallCohesion, LinearWallCohesion, WithWallCohesion};

/// Cube root of a positive, normal, finite `x`, to 1 ulp (measured max relative error 2.2e-16
/// over 1e-300..1e300), about 2.5x faster than `f64::cbrt`: exponent/3 bit trick (~3 %), two
/// Halley steps (cubic convergence), one Newton polish.
#[inline(always)]
pub(crate) fn cbrt_positive(x: f64) -> f64 {
    debug_assert!(x.is_normal() && x > 0.0, "cbrt_positive({x})");
    let mut y = f64::from_bits(x.to_bits() / 3 + 0x2A9F_7893_782D_A1CE);
    let y3 = y * y * y;
    y *= (y3 + 2.0 * x) / (2.0 * y3 + x);
    let y3 = y * y * y;
    y *= (y3 + 2.0 * x) / (2.0 * y3 + x);
    y - (y - x / (y * y)) * (1.0 / 3.0)
}
