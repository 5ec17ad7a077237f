//! Contact force models between two spheres, or a sphere and a wall (a wall is a sphere of
//! infinite radius and mass: r* = r, m* = m). Each model is one type behind [`ContactModel`];
//! the scene picks the combination once, so the inner loop has no dynamic dispatch.
//!
//! Sign conventions (used by every model):
//! - `overlap_m` is delta_n = r_i + r_j - |x_i - x_j|: positive in contact, negative for a gap.
//! - `normal` is the unit vector from j to i.
//! - `rel_velocity_m_s` is the velocity of i relative to j at the contact point (translation
//!   and rotation): v_i - v_j + (w_i x (-r_i n)) - (w_j x (r_j n)).
//! - The returned force acts on i; j receives its negative (Newton's third law).

/// Geometry and kinematics of one pair at the current step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairGeometry {
    /// Normal overlap delta_n, m (negative: gap).
    pub overlap_m: f64,
    /// Unit normal from j to i.
    pub normal: [f64; 3],
    /// Velocity of i relative to j at the contact point, m/s.
    pub rel_velocity_m_s: [f64; 3],
    /// Effective radius R* = (1/R_i + 1/R_j)^-1, m (seed eq. 6).
    pub r_star_m: f64,
    /// Effective mass m* = (1/m_i + 1/m_j)^-1, kg.
    pub m_star_kg: f64,
}

/// What a contact remembers between steps.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactState {
    /// Tangential spring displacement delta_t, m, kept in the tangent plane.
    pub tangential_overlap_m: [f64; 3],
    /// JKR: the contact formed and has not yet broken off (the hysteresis of seed eqs. 3-4).
    pub attached: bool,
}

/// Force of one contact on particle i.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactForce {
    /// Total force on i, N.
    pub force_n: [f64; 3],
    /// Normal component along `normal` (positive: repulsive), N.
    pub normal_n: f64,
}

pub trait ContactModel {
    /// Force on i for this step, updating the contact's state, or `None` when the pair is not
    /// (or no longer) in contact, in which case the caller drops the state.
    fn force(&self, pair: &PairGeometry, state: &mut ContactState, dt_s: f64) -> Option<ContactForce>;

    /// Largest gap (as a positive distance, m) at which the model can still act on a pair with
    /// effective radius `r_star_m` once attached. Neighbour lists must reach at least this far.
    fn reach_m(&self, r_star_m: f64) -> f64;
}
