//! Validation of the contact models against analytic results, integrating one or two spheres
//! with velocity-Verlet (translation and rotation) through the public `ContactModel` interface.
//!
//! Particles are the paper's (Table 3): d = 20 um, rho = 2600 kg/m^3, G = 1e7 Pa, nu = 0.25.
//! Run with `cargo test --release -p dem-solver contact -- --nocapture` to see the measured
//! values next to the analytic ones.

use dem_solver::contact::{
    ContactForce, ContactModel, ContactState, ElasticMaterial, HertzMindlin, HertzMindlinJkr,
    PairGeometry, WallElasticity,
};
use std::f64::consts::PI;

const RADIUS_M: f64 = 10e-6;
const DENSITY_KG_M3: f64 = 2600.0;
const FRICTION: f64 = 0.8;

fn particle_material() -> ElasticMaterial {
    ElasticMaterial::from_shear_modulus(1e7, 0.25).unwrap()
}

fn particle_mass_kg() -> f64 {
    4.0 / 3.0 * PI * RADIUS_M.powi(3) * DENSITY_KG_M3
}

// ---------------------------------------------------------------------------------------------
// A minimal two-body / body-wall DEM integrator.

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn add_scaled(a: &mut [f64; 3], s: f64, b: &[f64; 3]) {
    for k in 0..3 {
        a[k] += s * b[k];
    }
}

#[derive(Debug, Clone, Copy)]
struct Sphere {
    x: [f64; 3],
    v: [f64; 3],
    w: [f64; 3],
    r: f64,
    m: f64,
    /// Moment of inertia of a solid sphere, 2/5 m r^2.
    inertia: f64,
}

impl Sphere {
    fn paper(x: [f64; 3], v: [f64; 3]) -> Self {
        let m = particle_mass_kg();
        Self {
            x,
            v,
            w: [0.0; 3],
            r: RADIUS_M,
            m,
            inertia: 0.4 * m * RADIUS_M * RADIUS_M,
        }
    }
}

/// Two spheres i (index 0) and j (index 1), or sphere i against the plane z = 0 (wall below).
#[derive(Debug, Clone, Copy)]
enum Scene {
    Pair,
    Wall,
}

/// Per step, what the integrator observed.
#[derive(Debug, Clone, Copy, Default)]
struct Sample {
    t: f64,
    overlap: f64,
    force: Option<ContactForce>,
}

struct Run<M: ContactModel> {
    model: M,
    scene: Scene,
    b: [Sphere; 2],
    state: Option<ContactState>,
    dt: f64,
    t: f64,
    /// Force and torque on each body from the last evaluation.
    f: [[f64; 3]; 2],
    tq: [[f64; 3]; 2],
    last: Sample,
}

impl<M: ContactModel> Run<M> {
    fn new(model: M, scene: Scene, b: [Sphere; 2], dt: f64) -> Self {
        let mut run = Self {
            model,
            scene,
            b,
            state: None,
            dt,
            t: 0.0,
            f: [[0.0; 3]; 2],
            tq: [[0.0; 3]; 2],
            last: Sample::default(),
        };
        run.evaluate();
        run
    }

    fn geometry(&self) -> PairGeometry {
        let i = &self.b[0];
        match self.scene {
            Scene::Pair => {
                let j = &self.b[1];
                let d = [i.x[0] - j.x[0], i.x[1] - j.x[1], i.x[2] - j.x[2]];
                let dist = dot(&d, &d).sqrt();
                let n = [d[0] / dist, d[1] / dist, d[2] / dist];
                // v_i - v_j + w_i x (-r_i n) - w_j x (r_j n)   (mod.rs convention)
                let wi = cross(&i.w, &[-i.r * n[0], -i.r * n[1], -i.r * n[2]]);
                let wj = cross(&j.w, &[j.r * n[0], j.r * n[1], j.r * n[2]]);
                let v = [
                    i.v[0] - j.v[0] + wi[0] - wj[0],
                    i.v[1] - j.v[1] + wi[1] - wj[1],
                    i.v[2] - j.v[2] + wi[2] - wj[2],
                ];
                PairGeometry {
                    overlap_m: i.r + j.r - dist,
                    normal: n.into(),
                    rel_velocity_m_s: v.into(),
                    r_star_m: 1.0 / (1.0 / i.r + 1.0 / j.r),
                    m_star_kg: 1.0 / (1.0 / i.m + 1.0 / j.m),
                }
            }
            Scene::Wall => {
                let n = [0.0, 0.0, 1.0];
                let wi = cross(&i.w, &[0.0, 0.0, -i.r]);
                PairGeometry {
                    overlap_m: i.r - i.x[2],
                    normal: n.into(),
                    rel_velocity_m_s: [i.v[0] + wi[0], i.v[1] + wi[1], i.v[2] + wi[2]].into(),
                    r_star_m: i.r,
                    m_star_kg: i.m,
                }
            }
        }
    }

    fn evaluate(&mut self) {
        let g = self.geometry();
        let mut state = self.state.unwrap_or_default();
        let out = self.model.force(&g, &mut state, self.dt);
        self.state = out.map(|_| state);
        self.f = [[0.0; 3]; 2];
        self.tq = [[0.0; 3]; 2];
        if let Some(c) = out {
            let n: [f64; 3] = g.normal.into();
            let force_n: [f64; 3] = c.force_n.into();
            self.f[0] = force_n;
            self.tq[0] = cross(
                &[
                    -self.b[0].r * n[0],
                    -self.b[0].r * n[1],
                    -self.b[0].r * n[2],
                ],
                &force_n,
            );
            let fj = [-force_n[0], -force_n[1], -force_n[2]];
            self.f[1] = fj;
            self.tq[1] = cross(
                &[self.b[1].r * n[0], self.b[1].r * n[1], self.b[1].r * n[2]],
                &fj,
            );
        }
        self.last = Sample {
            t: self.t,
            overlap: g.overlap_m,
            force: out,
        };
    }

    fn bodies(&self) -> usize {
        match self.scene {
            Scene::Pair => 2,
            Scene::Wall => 1,
        }
    }

    /// One velocity-Verlet step (half kick, drift, force, half kick), DEM style: the force
    /// sees the half-step velocity.
    fn step(&mut self) -> Sample {
        let h = 0.5 * self.dt;
        for k in 0..self.bodies() {
            let b = &mut self.b[k];
            add_scaled(&mut b.v, h / b.m, &self.f[k]);
            add_scaled(&mut b.w, h / b.inertia, &self.tq[k]);
            let v = b.v;
            add_scaled(&mut b.x, self.dt, &v);
        }
        self.t += self.dt;
        self.evaluate();
        for k in 0..self.bodies() {
            let b = &mut self.b[k];
            add_scaled(&mut b.v, h / b.m, &self.f[k]);
            add_scaled(&mut b.w, h / b.inertia, &self.tq[k]);
        }
        self.last
    }
}

/// Summary of one collision.
#[derive(Debug, Clone, Copy)]
struct Impact {
    /// Contact duration, s, from the interpolated times where the overlap crosses zero.
    duration_s: f64,
    max_overlap_m: f64,
    max_normal_n: f64,
    /// Most negative net normal force seen (the dashpot's pull late in the rebound), N.
    min_normal_n: f64,
}

/// Steps until the contact has been made and lost (or `max_steps`).
fn collide<M: ContactModel>(run: &mut Run<M>, max_steps: usize) -> Impact {
    let mut prev = run.last;
    let mut t_in = None;
    let mut t_out = None;
    let (mut dmax, mut fmax, mut fmin) = (f64::MIN, 0.0f64, 0.0f64);
    for _ in 0..max_steps {
        let s = run.step();
        if t_in.is_none() && s.overlap > 0.0 && prev.overlap <= 0.0 {
            t_in = Some(prev.t + (s.t - prev.t) * (-prev.overlap) / (s.overlap - prev.overlap));
        }
        if let Some(f) = s.force {
            dmax = dmax.max(s.overlap);
            fmax = fmax.max(f.normal_n);
            fmin = fmin.min(f.normal_n);
        }
        if t_in.is_some() && s.overlap <= 0.0 && prev.overlap > 0.0 {
            t_out = Some(prev.t + (s.t - prev.t) * prev.overlap / (prev.overlap - s.overlap));
        }
        if t_out.is_some() && s.force.is_none() {
            break;
        }
        prev = s;
    }
    let (t_in, t_out) = (
        t_in.expect("no contact"),
        t_out.expect("contact did not end"),
    );
    Impact {
        duration_s: t_out - t_in,
        max_overlap_m: dmax,
        max_normal_n: fmax,
        min_normal_n: fmin,
    }
}

fn rel_err(measured: f64, reference: f64) -> f64 {
    (measured - reference).abs() / reference.abs()
}

/// Hertz reference values for a normal impact at approach speed v0 (Johnson, Contact
/// Mechanics, 11.2): delta_max = (15 m* v0^2 / (16 E* sqrt(R*)))^{2/5},
/// t_c = 2.868 (m*^2 / (R* E*^2 v0))^{1/5}, F_max = 4/3 E* sqrt(R*) delta_max^{3/2}.
fn hertz_reference(m_star: f64, r_star: f64, e_star: f64, v0: f64) -> (f64, f64, f64) {
    let d_max = (15.0 * m_star * v0 * v0 / (16.0 * e_star * r_star.sqrt())).powf(0.4);
    let t_c = 2.868 * (m_star * m_star / (r_star * e_star * e_star * v0)).powf(0.2);
    let f_max = 4.0 / 3.0 * e_star * r_star.sqrt() * d_max.powf(1.5);
    (t_c, d_max, f_max)
}

fn head_on_pair<M: ContactModel>(
    model: M,
    v0: f64,
    t_c_est: f64,
    steps_per_contact: f64,
) -> Run<M> {
    // i on +x moving -x, j at the origin moving +x; 1 % of a radius apart.
    let gap = 0.01 * RADIUS_M;
    let i = Sphere::paper([2.0 * RADIUS_M + gap, 0.0, 0.0], [-0.5 * v0, 0.0, 0.0]);
    let j = Sphere::paper([0.0; 3], [0.5 * v0, 0.0, 0.0]);
    Run::new(model, Scene::Pair, [i, j], t_c_est / steps_per_contact)
}

fn hm_pair(restitution: f64) -> HertzMindlin {
    let p = particle_material();
    HertzMindlin::between_particles(&p, &p, restitution, FRICTION).unwrap()
}

fn hm_wall(restitution: f64) -> HertzMindlin {
    HertzMindlin::against_wall(
        &particle_material(),
        &WallElasticity::Rigid,
        restitution,
        FRICTION,
    )
    .unwrap()
}

// ---------------------------------------------------------------------------------------------
// Hertz-Mindlin, normal direction.

#[test]
fn contact_hertz_undamped_impact_matches_duration_overlap_and_peak_force() {
    // Reference: Hertz theory (hertz_reference), within 1 % each; energy conserved (e = 1,
    // beta = 0) within 1e-4. dt = t_c / 200.
    let v0 = 0.01;
    let m_star = 0.5 * particle_mass_kg();
    let r_star = 0.5 * RADIUS_M;
    let e_star = hm_pair(1.0).e_star_pa();
    let (t_c, d_max, f_max) = hertz_reference(m_star, r_star, e_star, v0);
    let mut run = head_on_pair(hm_pair(1.0), v0, t_c, 200.0);
    let imp = collide(&mut run, 100_000);
    let v_out = run.b[0].v[0] - run.b[1].v[0];
    let (et, ed, ef, ee) = (
        rel_err(imp.duration_s, t_c),
        rel_err(imp.max_overlap_m, d_max),
        rel_err(imp.max_normal_n, f_max),
        rel_err(v_out, v0),
    );
    println!(
        "Hertz impact v0 = {v0} m/s: t_c {:.5e} vs {t_c:.5e} s (err {et:.2e}); delta_max {:.5e} vs {d_max:.5e} m (err {ed:.2e}); \
         F_max {:.5e} vs {f_max:.5e} N (err {ef:.2e}); rebound speed err {ee:.2e}",
        imp.duration_s, imp.max_overlap_m, imp.max_normal_n
    );
    assert!(
        et < 0.01,
        "contact duration {:e} s vs Hertz {t_c:e} s: error {et:.3e} > 1 %",
        imp.duration_s
    );
    assert!(
        ed < 0.01,
        "max overlap {:e} m vs Hertz {d_max:e} m: error {ed:.3e} > 1 %",
        imp.max_overlap_m
    );
    assert!(
        ef < 0.01,
        "max force {:e} N vs Hertz {f_max:e} N: error {ef:.3e} > 1 %",
        imp.max_normal_n
    );
    assert!(
        ee < 1e-4,
        "undamped rebound speed {v_out:e} vs {v0:e} m/s: error {ee:.3e} > 1e-4"
    );
    assert!(
        imp.min_normal_n >= 0.0,
        "undamped Hertz force never attractive"
    );
    // Momentum is exchanged symmetrically (Newton's third law through the integrator).
    let p = run.b[0].m * run.b[0].v[0] + run.b[1].m * run.b[1].v[0];
    assert!(
        p.abs() < 1e-12 * run.b[0].m * v0,
        "total momentum {p:e} kg m/s"
    );
}

/// Restitution of a head-on pair impact, -v_n,out / v_n,in.
fn measured_restitution<M: ContactModel>(
    model: M,
    v0: f64,
    steps_per_contact: f64,
) -> (f64, Impact) {
    let m_star = 0.5 * particle_mass_kg();
    let (t_c, _, _) = hertz_reference(m_star, 0.5 * RADIUS_M, hm_pair(1.0).e_star_pa(), v0);
    let mut run = head_on_pair(model, v0, t_c, steps_per_contact);
    let imp = collide(&mut run, 1_000_000);
    ((run.b[0].v[0] - run.b[1].v[0]) / v0, imp)
}

#[test]
fn contact_normal_restitution_matches_eq_12_for_0_1_0_55_0_9() {
    // Reference: the input restitution e (eq. 12 maps it to beta). With the net normal force
    // allowed to turn attractive (our choice, NOTE in hertz_mindlin.rs) the Tsuji-type dashpot
    // c ~ delta^{1/4} gives a restitution independent of the impact speed and equal to e:
    // within 0.5 % for e = 0.55 and 0.9, within 2 % for e = 0.1 (measured: 0.14 %, 0.003 %,
    // 1.2 %; at strong damping the entry into contact, where c ~ delta^{1/4} rises steeply, is
    // the largest time-discretisation error). Checked at the paper's extreme impact speeds 0.002
    // and 0.02 m/s, dt = t_c / 200.
    for &(e, tol) in &[(0.1, 0.02), (0.55, 0.005), (0.9, 0.005)] {
        for &v0 in &[0.002, 0.02] {
            let (e_meas, imp) = measured_restitution(hm_pair(e), v0, 200.0);
            let err = rel_err(e_meas, e);
            println!(
                "restitution e = {e}, v0 = {v0} m/s: measured {e_meas:.5} (err {err:.2e}); max tension {:.3e} of peak force",
                -imp.min_normal_n / imp.max_normal_n
            );
            assert!(
                err < tol,
                "e = {e}, v0 = {v0}: measured restitution {e_meas:.5}, error {err:.3e} > {tol}"
            );
        }
    }
}

/// Hertz-Mindlin with the net normal force clipped at zero: what we chose *not* to do.
struct Clipped(HertzMindlin);

impl ContactModel for Clipped {
    fn force(
        &self,
        pair: &PairGeometry,
        state: &mut ContactState,
        dt_s: f64,
    ) -> Option<ContactForce> {
        let mut f = self.0.force(pair, state, dt_s)?;
        if f.normal_n < 0.0 {
            for k in 0..3 {
                f.force_n[k] -= f.normal_n * pair.normal[k];
            }
            f.normal_n = 0.0;
        }
        Some(f)
    }
    fn reach_m(&self, r: f64) -> f64 {
        self.0.reach_m(r)
    }
}

#[test]
fn contact_clipping_the_net_normal_force_would_raise_restitution() {
    // docs/ARCHITECTURE.md, notes on the paper's equations: clipping at zero turns e = 0.55 into about 0.59. This pins why we do not clip:
    // the clipped variant must overshoot the input by more than 5 %, the unclipped one must not.
    let (e_clip, _) = measured_restitution(Clipped(hm_pair(0.55)), 0.01, 200.0);
    let (e_free, _) = measured_restitution(hm_pair(0.55), 0.01, 200.0);
    println!("e = 0.55: unclipped {e_free:.5}, clipped at zero {e_clip:.5}");
    assert!(
        e_clip > 0.55 * 1.05,
        "clipped restitution {e_clip:.4} should exceed 0.5775"
    );
    assert!(
        rel_err(e_free, 0.55) < 0.01,
        "unclipped restitution {e_free:.4}"
    );
}

#[test]
fn contact_restitution_at_the_paper_time_step() {
    // The paper's dt_dem = 1e-7 s resolves a 0.02 m/s particle-particle impact with only
    // t_c / dt ~ 33 steps. Reference: input e = 0.55, 2 % (the discretisation error is printed).
    let v0 = 0.02;
    let m_star = 0.5 * particle_mass_kg();
    let (t_c, _, _) = hertz_reference(m_star, 0.5 * RADIUS_M, hm_pair(1.0).e_star_pa(), v0);
    let (e_meas, _) = measured_restitution(hm_pair(0.55), v0, t_c / 1e-7);
    println!(
        "dt = 1e-7 s, t_c = {t_c:.3e} s ({:.1} steps): e measured {e_meas:.5}",
        t_c / 1e-7
    );
    assert!(
        rel_err(e_meas, 0.55) < 0.02,
        "restitution at dt = 1e-7 s: {e_meas:.5}"
    );
}

// ---------------------------------------------------------------------------------------------
// Hertz-Mindlin, oblique impacts on a rigid wall (z = 0, normal +z), sphere sliding along +x.

struct Oblique {
    /// Normal rebound speed, m/s (> 0).
    v_n1: f64,
    /// Tangential centre velocity after, m/s.
    v_t1: f64,
    /// Spin about y after, rad/s.
    w1: f64,
    /// Largest |F_t| / (mu F_n^el) seen during the contact.
    max_mobilisation: f64,
    /// Fraction of contact steps in which the Coulomb cap was binding.
    sliding_fraction: f64,
    /// Smallest contact-point tangential velocity v_t - r omega during the contact, m/s.
    min_u: f64,
}

fn oblique_impact(restitution: f64, v_n0: f64, v_t0: f64, steps_per_contact: f64) -> Oblique {
    let model = hm_wall(restitution);
    let (t_c, _, _) = hertz_reference(particle_mass_kg(), RADIUS_M, model.e_star_pa(), v_n0);
    let s = Sphere::paper([0.0, 0.0, RADIUS_M * 1.001], [v_t0, 0.0, -v_n0]);
    let mut run = Run::new(model, Scene::Wall, [s, s], t_c / steps_per_contact);
    let mut touched = false;
    let (mut mob, mut steps, mut slid, mut min_u) = (0.0f64, 0usize, 0usize, f64::MAX);
    for _ in 0..1_000_000 {
        let smp = run.step();
        match smp.force {
            Some(f) => {
                touched = true;
                steps += 1;
                let ft = (f.force_n[0].powi(2) + f.force_n[1].powi(2)).sqrt();
                let cap = FRICTION * model.elastic_normal_force_n(smp.overlap, RADIUS_M);
                let m = ft / cap;
                mob = mob.max(m);
                if m > 1.0 - 1e-9 {
                    slid += 1;
                }
                min_u = min_u.min(run.b[0].v[0] - RADIUS_M * run.b[0].w[1]);
            }
            None if touched => break,
            None => {}
        }
    }
    let b = run.b[0];
    assert!(
        b.v[1].abs() < 1e-15 && b.w[0].abs() < 1e-9 && b.w[2].abs() < 1e-9,
        "motion stays in the x-z plane"
    );
    Oblique {
        v_n1: b.v[2],
        v_t1: b.v[0],
        w1: b.w[1],
        max_mobilisation: mob,
        sliding_fraction: slid as f64 / steps as f64,
        min_u,
    }
}

#[test]
fn contact_oblique_wall_impact_sliding_transfers_mu_times_normal_impulse() {
    // Gross sliding throughout (v_t0 = 10 v_n0 > 7/2 mu (1 + e) v_n0 = 4.3 v_n0): the friction
    // impulse is mu times the normal impulse. Because the cap uses the elastic normal force and
    // the dashpot impulse integrates to zero over a contact, the reference is
    //   Delta v_t = mu (v_n0 + v_n1)                (measured normal rebound: within 0.5 %)
    //   Delta v_t = mu (1 + e) v_n0                  (input e: within 1 %)
    //   Delta omega = 5 Delta v_t / (2 r)            (solid sphere: within 1e-6)
    // and the contact point still slides forward at the end (v_t1 - r w1 > 0).
    let (e, v_n0, v_t0) = (0.55, 0.01, 0.1);
    let o = oblique_impact(e, v_n0, v_t0, 400.0);
    let dv_t = v_t0 - o.v_t1;
    let by_impulse = FRICTION * (v_n0 + o.v_n1);
    let by_input = FRICTION * (1.0 + e) * v_n0;
    let dw_ref = 2.5 * dv_t / RADIUS_M;
    let (e1, e2, e3) = (
        rel_err(dv_t, by_impulse),
        rel_err(dv_t, by_input),
        rel_err(o.w1, dw_ref),
    );
    println!(
        "sliding: dv_t = {dv_t:.6e} m/s vs mu (v_n0 + v_n1) {by_impulse:.6e} (err {e1:.2e}), vs mu (1+e) v_n0 {by_input:.6e} \
         (err {e2:.2e}); omega {:.6e} vs 5 dv_t / 2r {dw_ref:.6e} rad/s (err {e3:.2e}); sliding in {:.1} % of steps",
        o.w1,
        100.0 * o.sliding_fraction
    );
    assert!(
        e1 < 5e-3,
        "Delta v_t {dv_t:e} vs mu * normal impulse / m {by_impulse:e}: error {e1:.3e}"
    );
    assert!(
        e2 < 1e-2,
        "Delta v_t {dv_t:e} vs mu (1 + e) v_n0 {by_input:e}: error {e2:.3e}"
    );
    assert!(
        e3 < 1e-6,
        "spin {:e} vs 5 Delta v_t / (2 r) {dw_ref:e}: error {e3:.3e}",
        o.w1
    );
    assert!(
        o.v_t1 - RADIUS_M * o.w1 > 0.0,
        "contact point must still slide forward"
    );
    assert!(
        o.sliding_fraction > 0.95,
        "gross sliding expected, cap bound in {:.3} of steps",
        o.sliding_fraction
    );
    assert!(
        o.max_mobilisation <= 1.0 + 1e-12,
        "friction cap exceeded: {}",
        o.max_mobilisation
    );
}

/// The sticking-regime reference: the same contact law reduced to one normal and one tangential
/// degree of freedom (Maw, Barber and Fawcett's reduction): the contact point's tangential
/// displacement xi obeys (2/7) m xi'' = F_t, the effective mass of a solid sphere rolling on a
/// wall (1/m + r^2/I = 7/(2m)). Integrated with symplectic Euler at dt = t_c / 40000, with no
/// vector, no projection and no torque: what the 3D run must reproduce. Returns the
/// contact-point velocity after the impact.
fn reduced_oblique_reference(restitution: f64, v_n0: f64, u_t0: f64) -> (f64, f64) {
    let model = hm_wall(restitution);
    let m = particle_mass_kg();
    let r = RADIUS_M;
    let e_star = model.e_star_pa();
    let g_star = 1e7 / 1.75; // rigid wall: G* = G / (2 - nu)
    let damping = {
        let l = restitution.ln();
        -2.0 * (5.0f64 / 6.0).sqrt() * l / (l * l + PI * PI).sqrt()
    };
    let (t_c, _, _) = hertz_reference(m, r, e_star, v_n0);
    let dt = t_c / 40_000.0;
    let (mut delta, mut ddelta) = (0.0, v_n0); // overlap and its rate
    let (mut xi, mut u) = (0.0, u_t0); // tangential spring and contact-point velocity
    let mut started = false;
    loop {
        let (f_n, f_t) = if delta > 0.0 {
            started = true;
            let a = (r * delta).sqrt();
            let s_n = 2.0 * e_star * a;
            let f_el = 2.0 / 3.0 * s_n * delta;
            let c_n = damping * (s_n * m).sqrt();
            let s_t = 8.0 * g_star * a;
            let c_t = damping * (s_t * m).sqrt();
            xi += u * dt;
            let mut f_t = -s_t * xi - c_t * u;
            if f_t.abs() > FRICTION * f_el {
                f_t = FRICTION * f_el * f_t.signum();
                xi = -f_t / s_t;
            }
            (f_el + c_n * ddelta, f_t)
        } else if started {
            break;
        } else {
            (0.0, 0.0)
        };
        ddelta -= f_n / m * dt;
        u += 3.5 * f_t / m * dt;
        delta += ddelta * dt;
    }
    (-ddelta, u)
}

#[test]
fn contact_oblique_wall_impact_sticking_matches_the_reduced_stick_slip_reference() {
    // Small tangential speed (v_t0 = 0.1 v_n0, psi = v_t0 / (mu (1 + e) v_n0) = 0.08): the
    // contact sticks except for micro-slip where the cap mu F_n^el is small (start and end of the
    // contact). What we check, at e = 0.55 (the paper's) and e = 1 (no dashpot), dt = t_c / 4000:
    // - |Delta v_t| stays far below the sliding value mu (1 + e) v_n0 (< 10 % of it);
    // - Delta omega = 5 Delta v_t / (2 r) (angular momentum about the contact point), 1e-6;
    // - the contact-point velocity u = v_t - r omega after the impact matches the reduced 1D
    //   stick-slip reference (reduced_oblique_reference) within 1 % of u_0 (at t_c / 400 the
    //   3D run is 3 % off, first order in dt: the dashpots see the half-step velocity);
    // - the tangential spring makes the contact-point velocity reverse *during* the contact
    //   (min u < 0). NOTE: at the end of the contact u is forward again for this law:
    //   u_1/u_0 = +0.61 (e = 0.55) and +1.00 (e = 1) with nu = 0.25. EDEM's no-slip Mindlin
    //   spring F_t = -8 G* a delta_t is not Maw-Barber-Fawcett's incremental Mindlin-Deresiewicz
    //   law, whose stick regime ends with u reversed; the reduced reference shows the value
    //   belongs to the law, not to this implementation.
    for &(e, max_slip_frac) in &[(0.55, 0.25), (1.0, 1e-9)] {
        let (v_n0, v_t0) = (0.01, 0.001);
        let o = oblique_impact(e, v_n0, v_t0, 4000.0);
        let dv_t = v_t0 - o.v_t1;
        let sliding_dv = FRICTION * (1.0 + e) * v_n0;
        let u1 = o.v_t1 - RADIUS_M * o.w1;
        let (vn_ref, u1_ref) = reduced_oblique_reference(e, v_n0, v_t0);
        let dw_ref = 2.5 * dv_t / RADIUS_M;
        println!(
            "sticking e = {e}: dv_t = {dv_t:.4e} m/s ({:.4} of the sliding value); u1/u0 = {:.5} vs reduced reference {:.5} \
             (diff {:.2e} u0); min u/u0 during contact {:.3}; v_n1 {:.6e} vs {vn_ref:.6e}; cap bound in {:.1} % of steps, \
             max mobilisation {:.4}",
            dv_t / sliding_dv,
            u1 / v_t0,
            u1_ref / v_t0,
            (u1 - u1_ref).abs() / v_t0,
            o.min_u / v_t0,
            o.v_n1,
            100.0 * o.sliding_fraction,
            o.max_mobilisation
        );
        assert!(
            dv_t.abs() < 0.1 * sliding_dv,
            "e = {e}: |Delta v_t| = {dv_t:e} not below the sliding bound {sliding_dv:e}"
        );
        assert!(
            rel_err(o.w1, dw_ref) < 1e-6 || (o.w1 - dw_ref).abs() < 1e-9 * v_t0 / RADIUS_M,
            "spin {:e} vs 5 Delta v_t / (2 r) = {dw_ref:e}",
            o.w1
        );
        assert!(
            (u1 - u1_ref).abs() < 0.01 * v_t0,
            "e = {e}: contact-point velocity after impact {u1:e} vs reduced reference {u1_ref:e} m/s (u0 = {v_t0:e})"
        );
        assert!(
            o.min_u < 0.0,
            "e = {e}: contact-point velocity should reverse during the contact, min u = {:e}",
            o.min_u
        );
        assert!(
            rel_err(o.v_n1, vn_ref) < 1e-3,
            "e = {e}: normal rebound {:e} vs reference {vn_ref:e}",
            o.v_n1
        );
        assert!(
            o.sliding_fraction <= max_slip_frac,
            "e = {e}: cap bound in {:.3} of steps",
            o.sliding_fraction
        );
        assert!(
            o.max_mobilisation <= 1.0 + 1e-12,
            "friction cap exceeded: {}",
            o.max_mobilisation
        );
    }
}

// ---------------------------------------------------------------------------------------------
// JKR.

fn jkr_pair(restitution: f64, gamma: f64) -> HertzMindlinJkr {
    let p = particle_material();
    HertzMindlinJkr::between_particles(&p, &p, restitution, FRICTION, gamma).unwrap()
}

fn at_rest(overlap_m: f64) -> PairGeometry {
    PairGeometry {
        overlap_m,
        normal: [1.0, 0.0, 0.0].into(),
        rel_velocity_m_s: [0.0; 3].into(),
        r_star_m: 0.5 * RADIUS_M,
        m_star_kg: 0.5 * particle_mass_kg(),
    }
}

/// a_c^2 / R* for the paper's pair: the JKR length unit, m.
fn jkr_length(gamma: f64) -> f64 {
    let e_star = hm_pair(1.0).e_star_pa();
    let r_star = 0.5 * RADIUS_M;
    let a_c = (PI * gamma * r_star * r_star / (4.0 * e_star)).cbrt();
    a_c * a_c / r_star
}

#[test]
fn contact_jkr_quasistatic_pull_off_force_and_break_off_distance() {
    // Displacement-controlled, at rest (no damping): bring the pair to delta = +2 a_c^2/R*,
    // then separate in steps of 1e-5 a_c^2/R*. References (eqs. 3-4 as printed, jkr.rs NOTE):
    //   max tension 3 pi gamma R* (4.712e-6 N at gamma = 0.1), within 1e-6;
    //   break-off at delta_c = -3 a_c^2 / R* within one step; force there -5/3 pi gamma R*,
    //   within 5e-3 (sampled up to one step inside delta_c, where s - 1 <= sqrt(1e-5 / 6) and
    //   dF/ds = -4 pi gamma R*: at most 3.1e-3 relative).
    for &gamma in &[0.1, 0.001] {
        let m = jkr_pair(0.55, gamma);
        let r_star = 0.5 * RADIUS_M;
        let unit = jkr_length(gamma);
        let step = 1e-5 * unit;
        let mut s = ContactState::default();
        assert!(m.force(&at_rest(2.0 * unit), &mut s, 1e-7).is_some() && s.attached);
        let (mut k, mut max_tension, mut last_f, mut last_delta) = (0u32, 0.0f64, 0.0, 0.0);
        loop {
            let delta = 2.0 * unit - f64::from(k) * step;
            let Some(f) = m.force(&at_rest(delta), &mut s, 1e-7) else {
                break;
            };
            max_tension = max_tension.max(-f.normal_n);
            last_f = f.normal_n;
            last_delta = delta;
            k += 1;
        }
        assert!(!s.attached, "broken contact must be detached");
        let pull_off = 3.0 * PI * gamma * r_star;
        let dc = -3.0 * unit;
        let (ep, ed, ef) = (
            rel_err(max_tension, pull_off),
            (last_delta - dc).abs() / step,
            rel_err(last_f, -5.0 / 3.0 * PI * gamma * r_star),
        );
        println!(
            "JKR gamma = {gamma}: max tension {max_tension:.6e} vs 3 pi gamma R* {pull_off:.6e} N (err {ep:.1e}); last attached \
             delta {last_delta:.6e} vs delta_c {dc:.6e} m ({ed:.2} steps); force there {last_f:.5e} (err {ef:.1e})"
        );
        assert!(
            ep < 1e-6,
            "pull-off {max_tension:e} vs 3 pi gamma R* = {pull_off:e} N: error {ep:.2e}"
        );
        assert!(
            ed <= 1.0 + 1e-6,
            "break-off at {last_delta:e} vs delta_c = {dc:e} m: {ed} steps off"
        );
        assert!(
            ef < 5e-3,
            "force at break-off {last_f:e} vs -5/3 pi gamma R*: error {ef:.2e}"
        );
        assert!(
            rel_err(m.reach_m(r_star), -dc) < 1e-12,
            "reach_m must be |delta_c|"
        );
        if gamma == 0.1 {
            assert!(
                (pull_off - 4.712e-6).abs() < 1e-9,
                "docs/ARCHITECTURE.md, notes on the paper's equations: 4.7e-6 N for gamma = 0.1"
            );
        }
    }
}

#[test]
fn contact_jkr_hysteresis_forms_at_touch_and_breaks_at_delta_c() {
    // Approach from a gap: no force inside delta_c until the surfaces touch (delta > 0); then
    // attractive in tension down to delta_c; then None and detached; a new approach again
    // needs contact. At touch the force is -8/3 pi gamma R* (the snap-in of eqs. 3-4), within
    // 1e-6 at delta = 1e-9 a_c^2/R*.
    let gamma = 0.1;
    let m = jkr_pair(0.55, gamma);
    let r_star = 0.5 * RADIUS_M;
    let unit = jkr_length(gamma);
    let mut s = ContactState::default();
    // Approach.
    for &d in &[-3.5 * unit, -2.0 * unit, -0.5 * unit, -1e-6 * unit, 0.0] {
        assert!(
            m.force(&at_rest(d), &mut s, 1e-7).is_none(),
            "no force before touch at delta = {d:e}"
        );
        assert!(!s.attached);
    }
    let f0 = m
        .force(&at_rest(1e-9 * unit), &mut s, 1e-7)
        .expect("contact forms at touch");
    assert!(s.attached);
    let snap = -8.0 / 3.0 * PI * gamma * r_star;
    assert!(
        rel_err(f0.normal_n, snap) < 1e-6,
        "force at touch {:e} vs -8/3 pi gamma R* {snap:e}",
        f0.normal_n
    );
    // Load, unload into tension: attached and attractive all the way to delta_c.
    for &d in &[
        3.0 * unit,
        0.0,
        -0.5 * unit,
        -1.442 * unit,
        -2.9 * unit,
        -2.999 * unit,
    ] {
        let f = m
            .force(&at_rest(d), &mut s, 1e-7)
            .unwrap_or_else(|| panic!("detached early at delta = {d:e}"));
        if d <= 0.0 {
            assert!(
                f.normal_n < 0.0,
                "tension expected at delta = {d:e}, got {:e}",
                f.normal_n
            );
        }
    }
    // Zero force at s^3 = 6: delta_0 = (6^{4/3} - 4 6^{1/3}) a_c^2/R* = 3.634 a_c^2/R*.
    let d0 = (6f64.powf(4.0 / 3.0) - 4.0 * 6f64.cbrt()) * unit;
    let f_eq = m.force(&at_rest(d0), &mut s, 1e-7).unwrap().normal_n;
    assert!(
        f_eq.abs() < 1e-12 * snap.abs(),
        "force at the JKR equilibrium overlap {f_eq:e}"
    );
    // Break.
    assert!(m.force(&at_rest(-3.001 * unit), &mut s, 1e-7).is_none());
    assert!(!s.attached, "past delta_c the contact is detached");
    // Re-approach: again nothing until touch.
    assert!(m
        .force(&at_rest(-unit), &mut ContactState::default(), 1e-7)
        .is_none());
}

#[test]
fn contact_jkr_undamped_impact_loses_exactly_the_adhesion_work() {
    // e = 1 (no dashpot): the loading/unloading branch is conservative, so a pair leaves with
    //   1/2 m* v1^2 = 1/2 m* v0^2 - W,  W = -int_{delta_c}^{0} F d delta = (4.8 * 4^{1/3} + 0.8) pi gamma a_c^2
    // (eqs. 3-4 in s = sqrt(a/a_c): delta = (a_c^2/R*)(s^4 - 4s), F = pi gamma R* (s^6/3 - 2 s^3),
    // integrated from s = 1 to 4^{1/3}). gamma = 0.001: v_crit = sqrt(2 W / m*) = 0.0111 m/s.
    // Above v_crit: rebound speed within 1 % of sqrt(v0^2 - v_crit^2). Below: captured (still
    // attached after 20 Hertz contact times). dt = t_c / 1000.
    let gamma = 0.001;
    let unit = jkr_length(gamma);
    let r_star = 0.5 * RADIUS_M;
    let a_c2 = unit * r_star;
    let w = (4.8 * 4f64.cbrt() + 0.8) * PI * gamma * a_c2;
    let m_star = 0.5 * particle_mass_kg();
    let v_crit = (2.0 * w / m_star).sqrt();
    let e_star = hm_pair(1.0).e_star_pa();

    let v0 = 0.02;
    let (t_c, _, _) = hertz_reference(m_star, r_star, e_star, v0);
    let mut run = head_on_pair(jkr_pair(1.0, gamma), v0, t_c, 1000.0);
    let mut touched = false;
    for _ in 0..10_000_000 {
        let s = run.step();
        touched |= s.force.is_some();
        if touched && s.force.is_none() {
            break;
        }
    }
    assert!(
        touched && run.state.is_none(),
        "pair must separate above v_crit"
    );
    let v1 = run.b[0].v[0] - run.b[1].v[0];
    let v1_ref = (v0 * v0 - v_crit * v_crit).sqrt();
    let err = rel_err(v1, v1_ref);
    println!("JKR undamped impact gamma = {gamma}: v_crit {v_crit:.5e} m/s; v1 {v1:.6e} vs {v1_ref:.6e} m/s (err {err:.2e})");
    assert!(
        err < 0.01,
        "rebound {v1:e} vs sqrt(v0^2 - v_crit^2) = {v1_ref:e} m/s: error {err:.3e}"
    );

    let v0 = 0.9 * v_crit;
    let (t_c, _, _) = hertz_reference(m_star, r_star, e_star, v0);
    let mut run = head_on_pair(jkr_pair(1.0, gamma), v0, t_c, 1000.0);
    let mut touched = false;
    for _ in 0..20_000 {
        let s = run.step();
        touched |= s.force.is_some();
        assert!(
            !(touched && s.force.is_none()),
            "pair below v_crit must stay attached (t = {:e} s)",
            s.t
        );
    }
    assert!(touched);
}

#[test]
fn contact_jkr_jump_to_contact_releases_the_adhesion_energy_of_first_touch() {
    // A slow approach (0.01 m/s relative) of the paper's pair (gamma = 0.1 J/m^2), undamped:
    // the contact forms at first touch (delta = 0, s^3 = 4) already in tension,
    // F = -8/3 pi gamma R*, and pulls the pair in. At the zero-force overlap (s^3 = 6) the
    // relative speed peaks with all the work the adhesion has done,
    //   W = -int_0^{delta_eq} F d delta = -pi gamma a_c^2 [P(s)] from 4^{1/3} to 6^{1/3},
    //   P(s) = 2/15 s^10 - 4/3 s^7 + 2 s^4
    // (eqs. 3-4 in s, as in the adhesion-work test above): 1/2 m* v_peak^2 = 1/2 m* v0^2 + W.
    // For these soft (G = 1e7 Pa), sticky particles W is 1800 times the approach energy, so a
    // pair that touches at 5 mm/s each leaves the touch at about 0.2 m/s each, then rings down
    // with the dashpot (e = 0.55: within a few microseconds). Peak within 0.1 %.
    let gamma = 0.1;
    let unit = jkr_length(gamma);
    let r_star = 0.5 * RADIUS_M;
    let a_c2 = unit * r_star;
    let p = |s: f64| 2.0 / 15.0 * s.powi(10) - 4.0 / 3.0 * s.powi(7) + 2.0 * s.powi(4);
    let w = -PI * gamma * a_c2 * (p(6f64.cbrt()) - p(4f64.cbrt()));
    let m_star = 0.5 * particle_mass_kg();
    let v0 = 0.01;
    let v_peak_ref = (v0 * v0 + 2.0 * w / m_star).sqrt();
    // Time scale of the fast part: a Hertz impact at the peak speed.
    let (t_c, _, _) = hertz_reference(m_star, r_star, hm_pair(1.0).e_star_pa(), v_peak_ref);
    let mut run = head_on_pair(jkr_pair(1.0, gamma), v0, t_c, 2000.0);
    // The zero-force overlap, (s^4 - 4 s) a_c^2 / R* at s^3 = 6.
    let d_eq = (6f64.powf(4.0 / 3.0) - 4.0 * 6f64.cbrt()) * unit;
    let mut v_peak: f64 = 0.0;
    let (mut touched, mut passed) = (false, false);
    for _ in 0..2_000_000 {
        let s = run.step();
        touched |= s.force.is_some();
        passed |= s.overlap > d_eq;
        v_peak = v_peak.max((run.b[1].v[0] - run.b[0].v[0]).abs());
        // Through the zero-force overlap and back: the peak has been seen.
        if passed && s.overlap < d_eq {
            break;
        }
    }
    let err = rel_err(v_peak, v_peak_ref);
    println!(
        "JKR jump to contact: W = {w:.4e} J ({:.0} x the approach energy); peak relative speed {v_peak:.6e} vs {v_peak_ref:.6e} m/s (err {err:.2e})",
        w / (0.5 * m_star * v0 * v0)
    );
    assert!(
        touched && passed,
        "the pair never reached the zero-force overlap"
    );
    assert!(
        err < 1e-3,
        "peak relative speed {v_peak:e} vs the energy balance {v_peak_ref:e} m/s: error {err:.3e}"
    );
}

#[test]
fn contact_jkr_damped_paper_impact_sticks() {
    // The paper's pair (gamma = 0.1, e = 0.55) at the largest inlet speed 0.02 m/s: far below
    // v_crit = sqrt(2 W / m*) (0.5 m/s), so particles that collide agglomerate. Checks the
    // contact stays attached and comes to rest near the JKR equilibrium overlap 3.634 a_c^2/R*
    // (within 2 % of a_c^2/R*) after 200 Hertz contact times.
    let gamma = 0.1;
    let v0 = 0.02;
    let m_star = 0.5 * particle_mass_kg();
    let (t_c, _, _) = hertz_reference(m_star, 0.5 * RADIUS_M, hm_pair(1.0).e_star_pa(), v0);
    let mut run = head_on_pair(jkr_pair(0.55, gamma), v0, t_c, 200.0);
    let mut touched = false;
    for _ in 0..40_000 {
        let s = run.step();
        touched |= s.force.is_some();
        assert!(
            !(touched && s.force.is_none()),
            "detached at t = {:e} s",
            s.t
        );
    }
    let unit = jkr_length(gamma);
    let d0 = (6f64.powf(4.0 / 3.0) - 4.0 * 6f64.cbrt()) * unit;
    let d = run.last.overlap;
    println!("JKR damped paper impact: rest overlap {d:.5e} vs equilibrium {d0:.5e} m");
    assert!(
        (d - d0).abs() < 0.02 * unit,
        "rest overlap {d:e} vs JKR equilibrium {d0:e} m"
    );
}

// ---------------------------------------------------------------------------------------------
// Cost of one force call (informational; `cargo test --release -p dem-solver contact -- --ignored --nocapture`).

#[test]
#[ignore]
fn contact_force_call_cost() {
    // Throughput over 4096 independent contacts (as in a DEM force pass), and latency of one
    // contact called repeatedly (every call depends on the previous state).
    use std::hint::black_box;
    use std::time::Instant;
    fn time<M: ContactModel>(name: &str, m: &M) {
        let n_pairs = 4096;
        let pairs: Vec<PairGeometry> = (0..n_pairs)
            .map(|k| {
                let t = k as f64;
                let (c, s) = ((0.37 * t).cos(), (0.37 * t).sin());
                PairGeometry {
                    overlap_m: 1e-8 * (1.0 + 0.5 * (0.11 * t).sin()),
                    normal: [c * 0.6, s * 0.6, 0.8].into(),
                    rel_velocity_m_s: [1e-3 * s, -2e-3 * c, 3e-3 * (0.7 * t).sin()].into(),
                    r_star_m: 5e-6,
                    m_star_kg: 5.4e-12,
                }
            })
            .collect();
        let mut states = vec![
            ContactState {
                attached: true,
                ..Default::default()
            };
            n_pairs
        ];
        let sweeps = 2000;
        let mut acc = 0.0;
        let t0 = Instant::now();
        for _ in 0..sweeps {
            for (p, s) in black_box(&pairs).iter().zip(states.iter_mut()) {
                if let Some(f) = m.force(p, s, 1e-7) {
                    acc += f.force_n[0];
                }
            }
        }
        let thr = t0.elapsed().as_secs_f64() * 1e9 / (sweeps * n_pairs) as f64;
        let mut s = ContactState {
            attached: true,
            ..Default::default()
        };
        let n = 2_000_000;
        let t0 = Instant::now();
        for k in 0..n {
            if let Some(f) = m.force(black_box(&pairs[k % n_pairs]), &mut s, 1e-7) {
                acc += f.normal_n;
            }
        }
        let lat = t0.elapsed().as_secs_f64() * 1e9 / n as f64;
        println!("{name}: {thr:.1} ns per contact (independent contacts), {lat:.1} ns (dependent chain) ({acc:e})");
    }
    time("HertzMindlin", &hm_pair(0.55));
    time("HertzMindlinJkr", &jkr_pair(0.55, 0.1));
}
