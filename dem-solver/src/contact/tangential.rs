//! The Mindlin no-slip tangential part shared by every normal law (paper eqs. 9-11): a spring on
//! the accumulated tangential displacement, a dashpot, and a Coulomb cap with history reset.

use super::ContactState;
use nalgebra::Vector3;

/// Tangential spring-dashpot with Coulomb friction, EDEM's "Hertz-Mindlin (no slip)" tangential
/// force:
///
/// - F_t = -S_t delta_t with S_t = 8 G* a (paper eqs. 9-10; a = sqrt(R* delta_n) for Hertz, the
///   JKR contact radius for JKR),
/// - F_t^d = -2 sqrt(5/6) beta sqrt(S_t m*) v_t (paper eq. 11, corrected as in docs/ARCHITECTURE.md, notes on the paper's equations),
/// - |F_t + F_t^d| <= mu F_load; when the cap binds, the sum is scaled down to the cap and the
///   spring history is reset to it, delta_t = -F_t / S_t (the usual "history reset on sliding",
///   as in LIGGGHTS' `tangential history`).
///
/// NOTE: the friction load F_load is the *elastic repulsive* normal force, never the dashpot:
/// for Hertz 4/3 E* sqrt(R*) delta^{3/2}, for JKR the repulsive term 4 E* a^3 / (3 R*) (what
/// EDEM's JKR does: "friction depends on the positive repulsive part of the JKR normal force").
/// Reasons: (1) the dashpot pulls in tension at the end of a damped rebound, and friction from a
/// tension is not physical; (2) over a whole contact the dashpot impulse integrates to zero (its
/// force is c(delta) d(delta)/dt), so a fully sliding impact transfers exactly
/// mu * (normal impulse), the textbook result the validation tests check; (3) with adhesion the
/// net normal force passes through zero in a resting contact, which would leave agglomerates
/// without any friction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MindlinTangential {
    /// 8 G*, Pa: S_t = 8 G* a.
    eight_g_star_pa: f64,
    /// Coulomb friction coefficient mu, - (paper: 0.8).
    friction: f64,
}

impl MindlinTangential {
    /// `g_star_pa`: equivalent shear modulus G*, Pa; `friction`: Coulomb coefficient, -.
    pub fn new(g_star_pa: f64, friction: f64) -> Self {
        Self {
            eight_g_star_pa: 8.0 * g_star_pa,
            friction,
        }
    }

    /// Friction coefficient mu, -.
    pub fn friction(&self) -> f64 {
        self.friction
    }

    /// Tangential stiffness S_t = 8 G* a, N/m, for contact radius `a_m`.
    #[inline(always)]
    pub fn stiffness_n_m(&self, a_m: f64) -> f64 {
        self.eight_g_star_pa * a_m
    }

    /// Tangential force on i, N, updating the spring history in `state`.
    ///
    /// - `normal`: unit normal from j to i;
    /// - `v_t`: tangential relative velocity at the contact point (v_rel with its normal part
    ///   removed), m/s;
    /// - `s_t`: tangential stiffness S_t, N/m; `c_t`: dashpot coefficient
    ///   2 sqrt(5/6) |beta| sqrt(S_t m*), N s/m;
    /// - `friction_load_n`: the elastic repulsive normal force that the cap multiplies, N (>= 0).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)] // all scalars of the hot loop, no struct to build per call
    pub fn force(
        &self,
        normal: &Vector3<f64>,
        v_t: &Vector3<f64>,
        s_t: f64,
        c_t: f64,
        friction_load_n: f64,
        state: &mut ContactState,
        dt_s: f64,
    ) -> Vector3<f64> {
        let mut h = state.tangential_overlap_m;
        // Rotate the stored displacement into the current tangent plane (the pair turned since
        // the last step), keeping its length: project out the normal part, rescale.
        // (Below round-off, hn^2 <= 1e-16 |h|^2, the length changes by < 1e-16: project only.)
        let hn = h.dot(normal);
        let before = h.norm_squared();
        h -= normal * hn;
        if hn * hn > 1e-16 * before {
            let after = h.norm_squared();
            if after > 0.0 {
                h *= (before / after).sqrt();
            }
        }
        // Incremental tangential displacement of this step.
        h += v_t * dt_s;

        // paper eqs. 9 and 11.
        let mut f = h * -s_t - v_t * c_t;
        let cap = self.friction * friction_load_n;
        let f2 = f.norm_squared();
        if f2 > cap * cap {
            // Sliding: scale to the Coulomb cap and reset the spring to carry exactly that force.
            let ratio = cap / f2.sqrt();
            f *= ratio;
            h = if s_t > 0.0 {
                f * (-1.0 / s_t)
            } else {
                Vector3::zeros()
            };
        }
        state.tangential_overlap_m = h;
        f
    }
}
