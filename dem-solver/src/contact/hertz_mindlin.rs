//! Hertz-Mindlin (no slip), EDEM's default contact model (paper eqs. 7-13).

use super::material::{check_friction, check_modulus, wall_moduli};
use super::{
    damping_ratio_factor, effective_shear_modulus_pa, effective_youngs_modulus_pa, ContactForce,
    ContactModel, ContactParamError, ContactState, ElasticMaterial, MindlinTangential,
    PairGeometry, WallElasticity,
};

/// Hertz normal spring with the Tsuji-type dashpot, Mindlin no-slip tangential spring and
/// Coulomb friction:
///
/// - F_n = 4/3 E* sqrt(R*) delta^{3/2} (Hertz), with contact radius a = sqrt(R* delta);
/// - F_n^d = -2 sqrt(5/6) beta sqrt(S_n m*) v_n, S_n = 2 E* a (paper eqs. 7, 8, 12);
/// - tangential part: [`MindlinTangential`] with S_t = 8 G* a (paper eqs. 9-11), capped at
///   mu F_n (elastic normal force, see the NOTE there).
///
/// NOTE (no clipping of the normal force): the net normal force F_n + F_n^d is *not* clipped at
/// zero. Late in the rebound the dashpot (~ delta^{1/4} v) outgrows the spring (~ delta^{3/2})
/// and the net force turns slightly attractive until delta = 0. This is what EDEM and LIGGGHTS
/// (default `limitForce off`) do, and it is the only way eq. 12 maps the input restitution onto
/// the simulated one: with the net force clipped at zero the dashpot cannot brake the last part
/// of the rebound and e = 0.55 comes out near 0.59 (docs/ARCHITECTURE.md, notes on the paper's equations). The restitution measured with
/// this choice is pinned in `tests/contact_validation.rs`
/// (`normal_restitution_matches_eq_12_for_0_1_0_55_0_9`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HertzMindlin {
    /// Equivalent Young's modulus E*, Pa.
    e_star_pa: f64,
    /// -2 sqrt(5/6) beta, - (eq. 7 with beta from eq. 12).
    damping: f64,
    /// sqrt(S_t / S_n) = sqrt(4 G* / E*): the tangential dashpot from the normal one, one sqrt
    /// fewer per contact.
    sqrt_st_over_sn: f64,
    tangential: MindlinTangential,
}

impl HertzMindlin {
    /// From the equivalent moduli directly. `e_star_pa`, `g_star_pa` in Pa; `restitution` in
    /// (0, 1] (1: no damping); `friction` >= 0.
    pub fn from_effective(
        e_star_pa: f64,
        g_star_pa: f64,
        restitution: f64,
        friction: f64,
    ) -> Result<Self, ContactParamError> {
        let e_star_pa = check_modulus(e_star_pa)?;
        let g_star_pa =
            check_modulus(g_star_pa).map_err(|_| ContactParamError::ShearModulus(g_star_pa))?;
        Ok(Self {
            e_star_pa,
            damping: damping_ratio_factor(restitution)?,
            sqrt_st_over_sn: (4.0 * g_star_pa / e_star_pa).sqrt(),
            tangential: MindlinTangential::new(g_star_pa, check_friction(friction)?),
        })
    }

    /// Between two particles (equivalent moduli of paper eqs. 5 and 13 as corrected in docs/ARCHITECTURE.md, notes on the paper's equations).
    pub fn between_particles(
        a: &ElasticMaterial,
        b: &ElasticMaterial,
        restitution: f64,
        friction: f64,
    ) -> Result<Self, ContactParamError> {
        Self::from_effective(
            effective_youngs_modulus_pa(a, Some(b)),
            effective_shear_modulus_pa(a, Some(b)),
            restitution,
            friction,
        )
    }

    /// Between a particle and a wall (R* = r, m* = m at the call site).
    pub fn against_wall(
        particle: &ElasticMaterial,
        wall: &WallElasticity,
        restitution: f64,
        friction: f64,
    ) -> Result<Self, ContactParamError> {
        let (e, g) = wall_moduli(particle, wall);
        Self::from_effective(e, g, restitution, friction)
    }

    /// Equivalent Young's modulus E*, Pa.
    pub fn e_star_pa(&self) -> f64 {
        self.e_star_pa
    }

    /// The shared tangential part.
    pub fn tangential(&self) -> &MindlinTangential {
        &self.tangential
    }

    /// Elastic normal force 4/3 E* sqrt(R*) delta^{3/2}, N (0 for delta <= 0).
    #[inline]
    pub fn elastic_normal_force_n(&self, overlap_m: f64, r_star_m: f64) -> f64 {
        if overlap_m > 0.0 {
            4.0 / 3.0 * self.e_star_pa * (r_star_m * overlap_m).sqrt() * overlap_m
        } else {
            0.0
        }
    }
}

impl ContactModel for HertzMindlin {
    // Always inlined: the pair pass is this function plus a few loads (docs/BENCHMARKS.md).
    #[inline(always)]
    fn force(
        &self,
        pair: &PairGeometry,
        state: &mut ContactState,
        dt_s: f64,
    ) -> Option<ContactForce> {
        let delta = pair.overlap_m;
        if delta <= 0.0 || delta.is_nan() {
            return None;
        }
        let n = &pair.normal;
        let v = &pair.rel_velocity_m_s;
        let a = (pair.r_star_m * delta).sqrt();
        let s_n = 2.0 * self.e_star_pa * a; // paper eq. 8
        let f_elastic = (2.0 / 3.0) * s_n * delta; // = 4/3 E* sqrt(R*) delta^{3/2}
        let v_n = v.dot(n); // > 0: separating
        let c_n = self.damping * (s_n * pair.m_star_kg).sqrt(); // paper eq. 7
        let f_normal = f_elastic - c_n * v_n;

        let v_t = v - n * v_n;
        // paper eqs. 10-11, with sqrt(S_t m*) = sqrt(S_n m*) sqrt(S_t / S_n).
        let s_t = self.tangential.stiffness_n_m(a);
        let c_t = c_n * self.sqrt_st_over_sn;
        let f_t = self
            .tangential
            .force(n, &v_t, s_t, c_t, f_elastic, state, dt_s);

        Some(ContactForce {
            force_n: f_t + n * f_normal,
            normal_n: f_normal,
        })
    }

    #[inline]
    fn reach_m(&self, _r_star_m: f64) -> f64 {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn paper_pair(restitution: f64) -> HertzMindlin {
        let p = ElasticMaterial::from_shear_modulus(1e7, 0.25).unwrap();
        HertzMindlin::between_particles(&p, &p, restitution, 0.8).unwrap()
    }

    fn pair(overlap_m: f64, normal: [f64; 3], v: [f64; 3]) -> PairGeometry {
        PairGeometry {
            overlap_m,
            normal: normal.into(),
            rel_velocity_m_s: v.into(),
            r_star_m: 5e-6,
            m_star_kg: 5.445e-12,
        }
    }

    #[test]
    fn hertz_force_vanishes_at_zero_overlap_and_in_a_gap() {
        let m = paper_pair(0.55);
        let mut s = ContactState::default();
        let n = [0.0, 0.0, 1.0];
        assert!(m
            .force(&pair(0.0, n, [0.0, 0.0, -0.01]), &mut s, 1e-7)
            .is_none());
        assert!(m
            .force(&pair(-1e-9, n, [0.0, 0.0, -0.01]), &mut s, 1e-7)
            .is_none());
        assert!(m
            .force(&pair(f64::NAN, n, [0.0; 3]), &mut s, 1e-7)
            .is_none());
        // Continuity: F_n ~ delta^{3/2} -> 0 as delta -> 0 (no jump at first touch, no damping
        // jump either: c_n ~ delta^{1/4}).
        let f = m
            .force(&pair(1e-15, n, [0.0, 0.0, -0.01]), &mut s, 1e-7)
            .unwrap();
        assert!(
            f.normal_n > 0.0 && f.normal_n < 1e-9,
            "F_n at 1e-15 m overlap = {:e} N",
            f.normal_n
        );
    }

    #[test]
    fn hertz_normal_force_is_the_textbook_value() {
        // 4/3 E* sqrt(R*) delta^{3/2} with E* = 1.3333e7 Pa, R* = 5e-6 m, delta = 1e-8 m:
        // 4/3 * 1.33333e7 * 2.23607e-3 * 1e-12 = 3.97523e-8 N.
        let m = paper_pair(1.0);
        let mut s = ContactState::default();
        let f = m
            .force(&pair(1e-8, [1.0, 0.0, 0.0], [0.0; 3]), &mut s, 1e-7)
            .unwrap();
        let expected = 4.0 / 3.0 * (2.5e7 / 1.875) * (5e-6f64).sqrt() * 1e-12;
        assert!(
            (f.normal_n / expected - 1.0).abs() < 1e-13,
            "{} vs {}",
            f.normal_n,
            expected
        );
        assert_eq!(f.force_n, Vector3::new(f.normal_n, 0.0, 0.0));
    }

    #[test]
    fn swapping_i_and_j_gives_the_opposite_force() {
        // Newton's third law, including the tangential history: the (j, i) contact sees the
        // normal and the relative velocity reversed, and must return exactly minus the force.
        let m = paper_pair(0.55);
        let mut sij = ContactState::default();
        let mut sji = ContactState::default();
        for k in 0..200 {
            let t = k as f64;
            let ang = 1e-3 * t;
            let n = [ang.cos(), ang.sin(), 0.0];
            let v = [-0.01 * ang.cos() + 0.003, 0.004 * (0.1 * t).sin(), 0.002];
            let overlap = 1e-8 * (1.0 + (0.05 * t).sin() * 0.5);
            let fij = m.force(&pair(overlap, n, v), &mut sij, 1e-8).unwrap();
            let nji = [-n[0], -n[1], -n[2]];
            let vji = [-v[0], -v[1], -v[2]];
            let fji = m.force(&pair(overlap, nji, vji), &mut sji, 1e-8).unwrap();
            for c in 0..3 {
                assert!(
                    (fij.force_n[c] + fji.force_n[c]).abs()
                        <= 1e-12 * fij.force_n[c].abs().max(1e-12),
                    "step {k}: F_ij = {:?}, F_ji = {:?}",
                    fij.force_n,
                    fji.force_n
                );
            }
            assert_eq!(fij.normal_n, fji.normal_n);
        }
    }

    #[test]
    fn friction_cap_is_never_exceeded() {
        // |F_t| <= mu F_n^el (+ round-off) for any sequence of states; deterministic LCG.
        let m = paper_pair(0.55);
        let mut s = ContactState::default();
        let mut seed: u64 = 12345;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut slid = 0;
        for _ in 0..10_000 {
            let mut n = [rnd(), rnd(), rnd()];
            let l = Vector3::from(n).norm();
            n = [n[0] / l, n[1] / l, n[2] / l];
            let v = [0.1 * rnd(), 0.1 * rnd(), 0.1 * rnd()];
            let overlap = 2e-8 * (rnd() + 0.5001);
            let p = pair(overlap, n, v);
            let f = m.force(&p, &mut s, 1e-7).unwrap();
            let n = Vector3::from(n);
            let ft = f.force_n - n * f.normal_n;
            let cap = 0.8 * m.elastic_normal_force_n(overlap, p.r_star_m);
            let ft_mag = ft.norm();
            assert!(
                ft_mag <= cap * (1.0 + 1e-12),
                "|F_t| = {ft_mag:e} > mu F_n = {cap:e}"
            );
            if ft_mag > cap * (1.0 - 1e-9) {
                slid += 1;
            }
            // The history is kept in the tangent plane.
            let h = s.tangential_overlap_m;
            assert!(h.dot(&n).abs() <= 1e-12 * h.norm() + 1e-30);
        }
        assert!(
            slid > 100,
            "the test must exercise the cap, slid {slid} times"
        );
    }
}
