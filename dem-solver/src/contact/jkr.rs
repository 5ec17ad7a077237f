//! Hertz-Mindlin with JKR cohesion (paper eqs. 3-4 for the normal elastic force, eqs. 7-12 for
//! damping and the tangential part), as EDEM's "Hertz-Mindlin with JKR".

use super::material::{check_friction, check_modulus, wall_moduli};
use super::{
    cbrt_positive, damping_ratio_factor, effective_shear_modulus_pa, effective_youngs_modulus_pa,
    ContactForce, ContactModel, ContactParamError, ContactState, ElasticMaterial,
    MindlinTangential, PairGeometry, WallElasticity,
};

/// JKR normal law implemented exactly as printed in paper eqs. 3-4, with gamma the surface
/// energy density of the scene (the paper's SED, J/m^2):
///
/// ```text
/// F     = -4 sqrt(pi gamma E*) a^{3/2} + 4 E* a^3 / (3 R*)          (eq. 3, > 0 repulsive)
/// delta = a^2 / R* - sqrt(4 pi gamma a / E*)                        (eq. 4)
/// ```
///
/// NOTE (what this law is): it is the classic JKR solution with work of adhesion w = 2 gamma
/// (classic: F = 4E*a^3/(3R) - sqrt(8 pi w E* a^3), delta = a^2/R - sqrt(2 pi w a / E*)).
/// Its extremes, with a_c^3 = pi gamma R*^2 / (4 E*) and s = sqrt(a / a_c):
///
/// - eq. 4 becomes delta = (a_c^2 / R*) (s^4 - 4 s) and eq. 3 F = pi gamma R* (s^6/3 - 2 s^3);
/// - break-off (d delta / d a = 0, the end of the stable branch): s = 1, a = a_c,
///   delta_c = -3 a_c^2 / R* = -3 (pi gamma / (4 E*))^{2/3} R*^{1/3}, where the force is
///   -5/3 pi gamma R*; beyond delta_c eq. 4 has no solution and the contact breaks;
/// - largest tension (dF/da = 0): s^3 = 3, F = -3 pi gamma R* = -1.5 pi w R* (the classic JKR
///   pull-off force). EDEM's manual quotes 1.5 pi gamma R*, i.e. it reads gamma as w; we keep
///   the equations as printed (docs/ARCHITECTURE.md, notes on the paper's equations). For the paper's particles (R* = 5 um) and
///   gamma = 0.1 J/m^2: 4.71e-6 N, at delta = -1.44 a_c^2 / R*;
/// - first touch (delta = 0): s^3 = 4, F = -8/3 pi gamma R*; zero force at s^3 = 6.
///
/// Hysteresis (EDEM/LIGGGHTS): a contact forms when the surfaces touch (delta > 0 on approach;
/// in a gap before that, no force), then stays on the stable branch, attractive in tension, until
/// delta < delta_c, where it breaks (`attached = false`, `None`).
///
/// Contact radius from the overlap: with x = delta R* / a_c^2 >= -3, s is the largest real root
/// of the quartic s^4 - 4 s - x = 0, solved in closed form (Ferrari): with m the real root of the
/// resolvent cubic m^3 + x m - 2 = 0 (Cardano, arranged without cancellation),
/// s = (sqrt(2m) + sqrt(4 sqrt(2/m) - 2m)) / 2. Rewritten in physical units (see
/// `sqrt_contact_radius` in this file) this costs one cube root, four square roots and four
/// divisions per call: no iteration, no cached state, and no a_c (whose own cube root would
/// double the cost).
///
/// Damping as Hertz-Mindlin (eq. 7) with S_n = 2 E* a from the JKR contact radius; tangential
/// part as Hertz-Mindlin with S_t = 8 G* a, capped at mu times the repulsive term
/// 4 E* a^3 / (3 R*) of eq. 3 (EDEM's choice; see [`MindlinTangential`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HertzMindlinJkr {
    /// Equivalent Young's modulus E*, Pa.
    e_star_pa: f64,
    /// Surface energy density gamma (the paper's SED), J/m^2.
    surface_energy_j_m2: f64,
    /// pi gamma, N/m.
    pi_gamma: f64,
    /// k = pi gamma / (4 E*), m: a_c^3 = k R*^2.
    ac3_per_r2_m: f64,
    /// 1 / (27 k^2), 1/m^2.
    inv_27k2: f64,
    /// 4 sqrt(pi gamma E*), N/m^{3/2}: eq. 3's attractive coefficient.
    four_sqrt_pge: f64,
    /// -2 sqrt(5/6) beta, - (eq. 7 with beta from eq. 12).
    damping: f64,
    /// sqrt(S_t / S_n) = sqrt(4 G* / E*).
    sqrt_st_over_sn: f64,
    tangential: MindlinTangential,
}

/// sqrt(a), m^{1/2}, of the JKR contact radius a on the stable branch of eq. 4 at overlap
/// `delta` (m), or `None` past break-off (or for a NaN overlap).
/// `k` = pi gamma / (4 E*) (m), `inv_27k2` = 1 / (27 k^2), `inv_r` = 1 / R*.
///
/// NOTE (derivation): with a_c^3 = k R*^2, x = delta R* / a_c^2 and s = sqrt(a / a_c), eq. 4 is
/// the quartic s^4 - 4 s - x = 0 and we want its largest root (s >= 1 for x >= -3). Ferrari:
/// (s^2 + m)^2 = 2m (s + 1/m)^2 holds when m solves the resolvent cubic m^3 + x m - 2 = 0; it
/// has one real root for x >= -3 (a double root at x = -3), by Cardano m = u + v with
/// u^3 = 1 + sqrt(D), v = -x / (3u), D = 1 + x^3 / 27. u + v cancels for x > 0; u^3 + v^3 = 2
/// gives m = 2 / (u^2 + v^2 + x/3) instead, with all terms of one sign where it matters. Then
/// s = (sqrt(2m) + sqrt(4 sqrt(2/m) - 2m)) / 2. Scaled by powers of a_c, every quantity becomes
/// a_c-free:
///   D = 1 + delta^3 / (27 k^2 R*)   (D >= 0 <=> delta >= delta_c: the break-off test),
///   U = u a_c = cbrt((1 + sqrt(D)) k R*^2),
///   P = 9 U^4 + 3 delta R* U^2 + (delta R*)^2 = 9 U^2 a_c^2 (u^2 + v^2 + x/3)  (> 0),
///   M = m a_c = 18 k R*^2 U^2 / P,   a_c sqrt(2/m) = sqrt(P) / (3 U),
///   sqrt(a) = sqrt(a_c) s = (sqrt(2M) + sqrt(4 sqrt(P) / (3U) - 2M)) / 2.
/// Near break-off the inner square root vanishes like sqrt(delta - delta_c): the branch point
/// of eq. 4 itself, not a loss of accuracy of the formula.
#[inline(always)]
fn sqrt_contact_radius(delta: f64, r_star: f64, inv_r: f64, k: f64, inv_27k2: f64) -> Option<f64> {
    let d = 1.0 + delta * delta * delta * inv_27k2 * inv_r;
    if d < 0.0 || d.is_nan() {
        return None;
    }
    let kr2 = k * r_star * r_star;
    let u = cbrt_positive((1.0 + d.sqrt()) * kr2);
    let u2 = u * u;
    let dr = delta * r_star;
    let p = 9.0 * u2 * u2 + 3.0 * dr * u2 + dr * dr;
    let m = 18.0 * kr2 * u2 / p;
    let w = p.sqrt() / (3.0 * u);
    Some(0.5 * ((2.0 * m).sqrt() + (4.0 * w - 2.0 * m).max(0.0).sqrt()))
}

impl HertzMindlinJkr {
    /// From the equivalent moduli. `e_star_pa`, `g_star_pa` in Pa; `restitution` in (0, 1];
    /// `friction` >= 0; `surface_energy_j_m2` = gamma > 0 (a scene with gamma = 0 uses
    /// [`super::HertzMindlin`], docs/ARCHITECTURE.md, notes on the paper's equations).
    pub fn from_effective(
        e_star_pa: f64,
        g_star_pa: f64,
        restitution: f64,
        friction: f64,
        surface_energy_j_m2: f64,
    ) -> Result<Self, ContactParamError> {
        let e_star_pa = check_modulus(e_star_pa)?;
        let g_star_pa =
            check_modulus(g_star_pa).map_err(|_| ContactParamError::ShearModulus(g_star_pa))?;
        if !(surface_energy_j_m2.is_finite() && surface_energy_j_m2 > 0.0) {
            return Err(ContactParamError::SurfaceEnergy(surface_energy_j_m2));
        }
        let pi_gamma = std::f64::consts::PI * surface_energy_j_m2;
        Ok(Self {
            e_star_pa,
            surface_energy_j_m2,
            pi_gamma,
            ac3_per_r2_m: pi_gamma / (4.0 * e_star_pa),
            inv_27k2: 1.0 / (27.0 * (pi_gamma / (4.0 * e_star_pa)).powi(2)),
            four_sqrt_pge: 4.0 * (pi_gamma * e_star_pa).sqrt(),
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
        surface_energy_j_m2: f64,
    ) -> Result<Self, ContactParamError> {
        Self::from_effective(
            effective_youngs_modulus_pa(a, Some(b)),
            effective_shear_modulus_pa(a, Some(b)),
            restitution,
            friction,
            surface_energy_j_m2,
        )
    }

    /// Between a particle and a wall (R* = r, m* = m at the call site).
    pub fn against_wall(
        particle: &ElasticMaterial,
        wall: &WallElasticity,
        restitution: f64,
        friction: f64,
        surface_energy_j_m2: f64,
    ) -> Result<Self, ContactParamError> {
        let (e, g) = wall_moduli(particle, wall);
        Self::from_effective(e, g, restitution, friction, surface_energy_j_m2)
    }

    /// Surface energy density gamma, J/m^2.
    pub fn surface_energy_j_m2(&self) -> f64 {
        self.surface_energy_j_m2
    }

    /// The shared tangential part.
    pub fn tangential(&self) -> &MindlinTangential {
        &self.tangential
    }

    /// a_c = (pi gamma R*^2 / (4 E*))^{1/3}, m: the contact radius at break-off.
    #[inline]
    pub fn break_off_contact_radius_m(&self, r_star_m: f64) -> f64 {
        cbrt_positive(self.ac3_per_r2_m * r_star_m * r_star_m)
    }

    /// Break-off overlap delta_c = -3 a_c^2 / R*, m (negative: a gap): where d delta / d a = 0
    /// in eq. 4. An attached contact breaks when the overlap falls below it.
    #[inline]
    pub fn break_off_overlap_m(&self, r_star_m: f64) -> f64 {
        let a_c = self.break_off_contact_radius_m(r_star_m);
        -3.0 * a_c * a_c / r_star_m
    }

    /// Largest tensile force of eqs. 3-4, 3 pi gamma R*, N (reported positive).
    pub fn pull_off_force_n(&self, r_star_m: f64) -> f64 {
        3.0 * self.pi_gamma * r_star_m
    }

    /// Contact radius a, m, of an attached contact at overlap `overlap_m` (stable branch of
    /// eq. 4), or `None` beyond break-off.
    pub fn contact_radius_m(&self, overlap_m: f64, r_star_m: f64) -> Option<f64> {
        let sa = sqrt_contact_radius(
            overlap_m,
            r_star_m,
            1.0 / r_star_m,
            self.ac3_per_r2_m,
            self.inv_27k2,
        )?;
        Some(sa * sa)
    }

    /// Elastic normal force of eq. 3 (positive repulsive), N, of an attached contact, or `None`
    /// beyond break-off.
    pub fn elastic_normal_force_n(&self, overlap_m: f64, r_star_m: f64) -> Option<f64> {
        let a = self.contact_radius_m(overlap_m, r_star_m)?;
        Some(
            -4.0 * (self.pi_gamma * self.e_star_pa).sqrt() * a * a.sqrt()
                + 4.0 * self.e_star_pa / (3.0 * r_star_m) * a * a * a,
        )
    }
}

impl ContactModel for HertzMindlinJkr {
    const COHESIVE: bool = true;

    #[inline(always)]
    fn force(
        &self,
        pair: &PairGeometry,
        state: &mut ContactState,
        dt_s: f64,
    ) -> Option<ContactForce> {
        let delta = pair.overlap_m;
        if !state.attached {
            // A new contact forms only when the surfaces touch.
            if delta <= 0.0 || delta.is_nan() {
                return None;
            }
            state.attached = true;
        }
        let r = pair.r_star_m;
        let inv_r = 1.0 / r;
        let Some(sqrt_a) = sqrt_contact_radius(delta, r, inv_r, self.ac3_per_r2_m, self.inv_27k2)
        else {
            // Past delta_c = -3 a_c^2 / R*: break-off (also drops a NaN overlap).
            state.attached = false;
            return None;
        };
        // eq. 3: -4 sqrt(pi gamma E*) a^{3/2} + 4 E* a^3 / (3 R*).
        let a = sqrt_a * sqrt_a;
        let a32 = a * sqrt_a;
        let f_repulsive = (4.0 / 3.0) * self.e_star_pa * inv_r * a32 * a32;
        let f_elastic = f_repulsive - self.four_sqrt_pge * a32;

        let n = &pair.normal;
        let v = &pair.rel_velocity_m_s;
        let s_n = 2.0 * self.e_star_pa * a; // eq. 8 with the JKR contact radius
        let v_n = v.dot(n);
        let c_n = self.damping * (s_n * pair.m_star_kg).sqrt(); // eq. 7
        let f_normal = f_elastic - c_n * v_n;

        let v_t = v - n * v_n;
        let s_t = self.tangential.stiffness_n_m(a);
        let c_t = c_n * self.sqrt_st_over_sn;
        let f_t = self
            .tangential
            .force(n, &v_t, s_t, c_t, f_repulsive, state, dt_s);

        Some(ContactForce {
            force_n: f_t + n * f_normal,
            normal_n: f_normal,
        })
    }

    /// |delta_c| = 3 a_c^2 / R*, m.
    #[inline]
    fn reach_m(&self, r_star_m: f64) -> f64 {
        -self.break_off_overlap_m(r_star_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::HertzMindlin;
    use std::f64::consts::PI;

    const R_STAR: f64 = 5e-6;

    fn paper_jkr(gamma: f64) -> HertzMindlinJkr {
        let p = ElasticMaterial::from_shear_modulus(1e7, 0.25).unwrap();
        HertzMindlinJkr::between_particles(&p, &p, 0.55, 0.8, gamma).unwrap()
    }

    #[test]
    fn quartic_root_is_accurate_over_the_whole_branch() {
        // s^4 - 4 s - x = 0 for x from break-off (-3) to deep overlap; residual relative to the
        // largest term, and monotonicity of the branch. Dimensionless: k = 1 and R* = 1 make
        // a_c = 1, x = delta and s = sqrt(a).
        let ratio = |x: f64| sqrt_contact_radius(x, 1.0, 1.0, 1.0, 1.0 / 27.0).unwrap();
        let mut prev = 0.0;
        let mut worst: f64 = 0.0;
        for k in 0..=20_000 {
            let t = k as f64 / 20_000.0;
            let x = -3.0 + (1e8f64.ln() * t).exp() - 1.0; // -3 .. ~1e8, dense near -3
            let s = ratio(x);
            let res = (s.powi(4) - 4.0 * s - x).abs() / (s.powi(4) + 4.0 * s + x.abs());
            worst = worst.max(res);
            assert!(s >= 1.0 && s >= prev, "x = {x}: s = {s} after {prev}");
            prev = s;
        }
        assert!(worst < 1e-14, "worst relative residual {worst:e}");
        assert!((ratio(-3.0) - 1.0).abs() < 1e-15, "s(-3) = {}", ratio(-3.0));
        assert!((ratio(0.0) - 4f64.cbrt()).abs() < 1e-15);
        assert!(sqrt_contact_radius(-3.0 - 1e-12, 1.0, 1.0, 1.0, 1.0 / 27.0).is_none());
    }

    #[test]
    fn law_round_trips_eq_4() {
        // delta(a(delta)) = delta from eq. 4 as printed, for both signs of delta.
        let m = paper_jkr(0.1);
        let dc = m.break_off_overlap_m(R_STAR);
        for &delta in &[dc * 0.999_999, dc * 0.5, -1e-9, 0.0, 1e-10, 1e-8, 1e-7] {
            let a = m.contact_radius_m(delta, R_STAR).unwrap();
            let back = a * a / R_STAR - (4.0 * PI * 0.1 * a / m.e_star_pa).sqrt();
            assert!(
                (back - delta).abs() < 1e-12 * dc.abs(),
                "delta = {delta:e}: eq. 4 gives {back:e}"
            );
        }
        assert!(m.contact_radius_m(dc * 1.000_001, R_STAR).is_none());
    }

    #[test]
    fn extremes_of_the_law_are_the_analytic_ones() {
        let gamma = 0.1;
        let m = paper_jkr(gamma);
        let e_star = 2.5e7 / 1.875;
        // a_c^3 = pi gamma R*^2 / (4 E*); delta_c = -3 a_c^2 / R*.
        let a_c = (PI * gamma * R_STAR * R_STAR / (4.0 * e_star)).cbrt();
        let dc = m.break_off_overlap_m(R_STAR);
        assert!((dc / (-3.0 * a_c * a_c / R_STAR) - 1.0).abs() < 1e-14);
        // d delta / d a = 0 at a_c (eq. 4).
        let ddelta = 2.0 * a_c / R_STAR - 0.5 * (4.0 * PI * gamma / e_star).sqrt() / a_c.sqrt();
        assert!(
            ddelta.abs() < 1e-12 * (2.0 * a_c / R_STAR),
            "d delta/da at a_c = {ddelta:e}"
        );
        // Force at break-off -5/3 pi gamma R*, at touch -8/3 pi gamma R*.
        // (Evaluated a hair inside delta_c: s - 1 ~ sqrt((x + 3) / 6) = 7e-7 there.)
        let f_c = m
            .elastic_normal_force_n(dc * (1.0 - 1e-12), R_STAR)
            .unwrap();
        assert!(
            (f_c / (-5.0 / 3.0 * PI * gamma * R_STAR) - 1.0).abs() < 1e-5,
            "F(delta_c) = {f_c:e}"
        );
        let f_0 = m.elastic_normal_force_n(0.0, R_STAR).unwrap();
        assert!(
            (f_0 / (-8.0 / 3.0 * PI * gamma * R_STAR) - 1.0).abs() < 1e-13,
            "F(0) = {f_0:e}"
        );
        // Pull-off 3 pi gamma R* = 4.712e-6 N for the paper's particles (docs/ARCHITECTURE.md, notes on the paper's equations: 4.7e-6 N).
        assert!((m.pull_off_force_n(R_STAR) - 4.712_389e-6).abs() < 1e-12);
        assert!((m.reach_m(R_STAR) + dc).abs() == 0.0);
        // A bonded pair at rest sits at the zero of eq. 3: a_0^3 = 9 pi gamma R*^2 / E*, and
        // eq. 4 gives delta_0 = a_0^2 / R* - sqrt(4 pi gamma a_0 / E*) = 0.2027 um, the overlap
        // `contact-history` reads from case 2's frames (docs/ENGINES.md, "Case 2 to 1 s").
        let a_0 = (9.0 * PI * gamma * R_STAR * R_STAR / e_star).cbrt();
        let d_0 = a_0 * a_0 / R_STAR - (4.0 * PI * gamma * a_0 / e_star).sqrt();
        assert!((d_0 - 0.2027e-6).abs() < 1e-10, "delta_0 = {d_0:e}");
        let f = |d: f64| m.elastic_normal_force_n(d, R_STAR).unwrap();
        assert!(
            f(d_0).abs() < 1e-9 * m.pull_off_force_n(R_STAR),
            "F(delta_0) = {:e}",
            f(d_0)
        );
        assert!(f(0.99 * d_0) < 0.0 && f(1.01 * d_0) > 0.0);
    }

    #[test]
    fn vanishing_surface_energy_gives_hertz() {
        // gamma -> 0: eq. 3-4 tend to Hertz (4/3 E* sqrt(R*) delta^{3/2}); at gamma = 1e-12
        // the attractive term is ~ (gamma)^{1/3} relative: below 1e-3 here.
        let p = ElasticMaterial::from_shear_modulus(1e7, 0.25).unwrap();
        let jkr = HertzMindlinJkr::between_particles(&p, &p, 0.55, 0.8, 1e-12).unwrap();
        let hm = HertzMindlin::between_particles(&p, &p, 0.55, 0.8).unwrap();
        for &delta in &[1e-9, 1e-8, 1e-7] {
            let fj = jkr.elastic_normal_force_n(delta, R_STAR).unwrap();
            let fh = hm.elastic_normal_force_n(delta, R_STAR);
            assert!(
                (fj / fh - 1.0).abs() < 1e-3,
                "delta {delta:e}: JKR {fj:e} vs Hertz {fh:e}"
            );
        }
    }

    #[test]
    fn swapping_i_and_j_gives_the_opposite_force() {
        let m = paper_jkr(0.1);
        let mut sij = ContactState::default();
        let mut sji = ContactState::default();
        for k in 0..300 {
            let t = k as f64;
            let n = [(1e-3 * t).cos(), 0.0, (1e-3 * t).sin()];
            let v = [0.002, -0.001 * (0.1 * t).cos(), 0.003];
            let overlap = 2e-8 * (0.03 * t).cos(); // goes into tension, stays attached
            let g = |n: [f64; 3], v: [f64; 3]| PairGeometry {
                overlap_m: overlap,
                normal: n.into(),
                rel_velocity_m_s: v.into(),
                r_star_m: R_STAR,
                m_star_kg: 5.445e-12,
            };
            let fij = m.force(&g(n, v), &mut sij, 1e-8);
            let fji = m.force(
                &g([-n[0], -n[1], -n[2]], [-v[0], -v[1], -v[2]]),
                &mut sji,
                1e-8,
            );
            let (fij, fji) = (fij.unwrap(), fji.unwrap());
            for c in 0..3 {
                assert!(
                    (fij.force_n[c] + fji.force_n[c]).abs()
                        <= 1e-12 * fij.force_n[c].abs().max(1e-15)
                );
            }
            // Coulomb cap: |F_t| <= mu * 4 E* a^3 / (3 R*), also in tension.
            let a = m.contact_radius_m(overlap, R_STAR).unwrap();
            let cap = 0.8 * 4.0 * m.e_star_pa * a.powi(3) / (3.0 * R_STAR);
            let ft: f64 = (0..3)
                .map(|c| (fij.force_n[c] - fij.normal_n * n[c]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(
                ft <= cap * (1.0 + 1e-9),
                "step {k}: |F_t| = {ft:e} > cap {cap:e}"
            );
        }
    }
}
