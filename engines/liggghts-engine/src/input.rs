//! The scene as a LIGGGHTS 3.8 input: the commands that build the particles, the contact
//! model, the walls, gravity and the slot the fluid force goes into.
//!
//! Every scene key is either mapped onto LIGGGHTS or refused here, naming the key: a force the
//! scene asks for is never dropped silently. The commands follow
//! `scripts/liggghts/dense-bed.in` (the side-by-side benchmark with `dem-solver`).

use crate::cohesion;
use crate::insertion::{self, GONE_GROUP, OPEN_SIDE_MARGIN_DIAMETERS};
use cfddem_scene::{DragUpdate, MaterialSection, NormalModel, PlaneWall, Scene, WallCohesionModel};
use std::path::{Path, PathBuf};

/// Id of the `fix property/atom` holding the fluid's part of each particle (see
/// `FLUID_COLUMNS`).
pub const FLUID_FORCE_FIX: &str = "fluid_force";
/// Its columns: "interval": F_x, F_y, F_z (N), 0...; "substep": u_x, u_y, u_z (m/s), K_D
/// (N s/m), F_p,x, F_p,y, F_p,z (N).
pub const FLUID_COLUMNS: usize = 7;

/// Wall Young's modulus as a multiple of the particles': a rigid wall, as `dem-solver`'s
/// `WallElasticity::Rigid` (1e9 E leaves E* = E / (1 - nu^2) to 9 digits; the benchmark's
/// choice, docs/BENCHMARKS.md).
const RIGID_WALL_FACTOR: f64 = 1e9;
/// Neighbour-list skin as a fraction of the particle diameter (`dem-solver`'s SKIN_FRACTION).
const SKIN_FRACTION: f64 = 0.1;
/// Half-width of the box around the particles when the scene has no `[domain]`, in particle
/// diameters; the box is shrink-wrapped (`boundary m m m`), so this only sizes the first bins.
const FREE_BOX_MARGIN_DIAMETERS: f64 = 5.0;

/// A scene this engine does not run, and why: `<file>: `<key>` = <value>: <reason>`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}: `{key}` = {value}: {reason}")]
pub struct SceneRefusal {
    pub path: PathBuf,
    pub key: String,
    pub value: String,
    pub reason: String,
}

/// The LIGGGHTS side of a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct LiggghtsInput {
    /// Commands in order; after them the system is ready for `run`. Write [`Self::atoms`]
    /// first: the commands read it.
    pub commands: Vec<String>,
    /// The scene's initial particles as a LIGGGHTS data file (`read_data`: the box, then each
    /// atom's id, type, diameter, density and position, and the velocities where the scene
    /// gives them), and where the commands read it; `None` for a scene that starts empty.
    /// One file instead of one `create_atoms` per particle: each of those rebuilds the atom
    /// map, so N of them cost N^2 (25-57 s for 1e5 particles, docs/SCALING.md).
    pub atoms: Option<(PathBuf, String)>,
    /// Gravity less buoyancy, m/s^2: g (1 - rho_f / rho_p) (g with `coupling.buoyancy =
    /// false`), as `dem-solver` applies it.
    pub reduced_gravity_m_s2: [f64; 3],
}

impl LiggghtsInput {
    /// Writes the data file of the initial particles where the commands read it (rank 0
    /// alone: LIGGGHTS' `read_data` reads on rank 0 and sends each rank its atoms).
    pub fn write_atoms(&self) -> std::io::Result<()> {
        match &self.atoms {
            Some((file, text)) => std::fs::write(file, text),
            None => Ok(()),
        }
    }
}

/// Builds the LIGGGHTS input of `scene` (read from `path`) for one process, or refuses the
/// scene; the initial particles go to the data file `atoms_file` ([`LiggghtsInput::atoms`]).
pub fn build(scene: &Scene, path: &Path, atoms_file: &Path) -> Result<LiggghtsInput, SceneRefusal> {
    build_on(scene, path, 1, atoms_file)
}

/// [`build`] for `ranks` MPI ranks: the same commands but the processor grid
/// ([`processor_grid`]).
pub fn build_on(
    scene: &Scene,
    path: &Path,
    ranks: usize,
    atoms_file: &Path,
) -> Result<LiggghtsInput, SceneRefusal> {
    let refuse = |key: &str, value: String, reason: &str| SceneRefusal {
        path: path.to_owned(),
        key: key.to_owned(),
        value,
        reason: reason.to_owned(),
    };
    check_supported(scene, &refuse)?;
    // A charge is computed on rank 0 with the shared law (`crate::coulomb`), which checks its
    // own keys.
    crate::coulomb::CoulombOnLiggghts::from_scene(scene, path)?;

    let p = &scene.particles;
    let d = p.diameter_m;
    let dem = &scene.dem;
    let mut c: Vec<String> = Vec::new();
    let mut push = |s: String| c.push(s);

    push("units si".into());
    // The rigid wall's modulus is above 1e9 Pa, which SI units refuse without this.
    push("hard_particles yes".into());
    push("atom_style granular".into());
    // An atom map for lammps_gather_atoms; no sorting, so slots keep their order.
    push("atom_modify map array sort 0 0.0".into());
    let (lo, hi, boundary) = match &scene.domain {
        Some(dom) => {
            let b: Vec<&str> = dom
                .periodic
                .iter()
                .map(|&per| if per { "p" } else { "f" })
                .collect();
            (dom.min_m, dom.max_m, b.join(" "))
        }
        None => {
            let margin = FREE_BOX_MARGIN_DIAMETERS * d;
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            for x in &p.positions_m {
                for k in 0..3 {
                    lo[k] = lo[k].min(x[k]);
                    hi[k] = hi[k].max(x[k]);
                }
            }
            if p.positions_m.is_empty() {
                (lo, hi) = ([0.0; 3], [0.0; 3]);
            }
            (
                lo.map(|v| v - margin),
                hi.map(|v| v + margin),
                "m m m".to_owned(),
            )
        }
    };
    // An open x side (outlet, inlet): the box reaches beyond it, so that a particle crossing
    // it during an interval is still an atom when the engine removes it (`crate::insertion`).
    let (mut lo, mut hi) = (lo, hi);
    let periodic_x = scene.domain.as_ref().is_some_and(|dom| dom.periodic[0]);
    if !periodic_x {
        let margin = OPEN_SIDE_MARGIN_DIAMETERS * d;
        if let Some(x) = dem.outlet_x_m {
            hi[0] = hi[0].max(x) + margin;
        }
        if let Some(x) = dem.inlet_x_m {
            lo[0] = lo[0].min(x) - margin;
        }
    }
    push(format!("boundary {boundary}"));
    push("newton off".into());
    push("communicate single vel yes".into());
    let [px, py, pz] = processor_grid(ranks, &p.positions_m, d, lo, hi);
    push(format!("processors {px} {py} {pz}"));
    // Type 1: the particles; type 2: the walls. The box and the initial particles from the
    // data file, or an empty box.
    let atoms = initial_atoms(scene, lo, hi);
    match &atoms {
        // Quoted: a folder name may hold spaces, which would split the argument.
        Some(_) => push(format!("read_data \"{}\"", atoms_file.display())),
        None => {
            push(format!(
                "region domain block {:e} {:e} {:e} {:e} {:e} {:e} units box",
                lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
            ));
            push("create_box 2 domain".into());
        }
    }
    push(format!("neighbor {:e} bin", SKIN_FRACTION * d));
    // A rebuild check every step, triggered by half-skin displacement, as dem-solver's.
    push("neigh_modify delay 0".into());

    match &dem.material {
        Some(m) => {
            let e = youngs_modulus_pa(m);
            push(format!(
                "fix m1 all property/global youngsModulus peratomtype {e:e} {:e}",
                RIGID_WALL_FACTOR * e
            ));
            let nu = m.poisson_ratio;
            push(format!(
                "fix m2 all property/global poissonsRatio peratomtype {nu:e} {nu:e}"
            ));
            let r = m.restitution;
            push(format!(
                "fix m3 all property/global coefficientRestitution peratomtypepair 2 {r:e} {r:e} {r:e} {r:e}"
            ));
            let f = m.friction;
            push(format!(
                "fix m4 all property/global coefficientFriction peratomtypepair 2 {f:e} {f:e} {f:e} {f:e}"
            ));
            // The paper's cohesion on LIGGGHTS' `cohesion sjkr`, of the same pull-off force
            // (`crate::cohesion`); type pair (1, 2) is the walls'.
            let (k_pair, k_wall) = cohesion_energy_densities(m, d);
            if k_pair > 0.0 || k_wall > 0.0 {
                push(format!(
                    "fix m5 all property/global cohesionEnergyDensity peratomtypepair 2 {k_pair:e} {k_wall:e} {k_wall:e} 0"
                ));
            }
            let cohesion = if k_pair > 0.0 { " cohesion sjkr" } else { "" };
            push(format!(
                "pair_style gran model hertz tangential history{cohesion}"
            ));
            push("pair_coeff * *".into());
        }
        None => push("pair_style none".into()),
    }
    push(format!("timestep {:e}", scene.coupling.dt_dem_s));

    if !p.positions_m.is_empty() {
        push(format!("set type 1 diameter {d:e}"));
        push(format!("set type 1 density {:e}", p.density_kg_m3));
        let v = p.initial_velocity_m_s;
        if v != [0.0; 3] && p.velocities_m_s.is_none() {
            push(format!(
                "velocity all set {:e} {:e} {:e} units box",
                v[0], v[1], v[2]
            ));
        }
    }

    let buoyancy = scene
        .buoyancy_fluid_density_kg_m3()
        .map_or(1.0, |rho_f| 1.0 - rho_f / p.density_kg_m3);
    let g = scene.run.gravity_m_s2.map(|gk| gk * buoyancy);
    let g_norm = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    if g_norm > 0.0 {
        push(format!(
            "fix gravity all gravity {g_norm:e} vector {:e} {:e} {:e}",
            g[0] / g_norm,
            g[1] / g_norm,
            g[2] / g_norm
        ));
    }
    if let Some(m) = &dem.material {
        let wall_model = if cohesion_energy_densities(m, d).1 > 0.0 {
            "model hertz tangential history cohesion sjkr"
        } else {
            "model hertz tangential history"
        };
        for (i, w) in dem.planes.iter().enumerate() {
            let (axis, at) = axis_plane(w).expect("checked in check_supported");
            push(format!(
                "fix wall{i} all wall/gran {wall_model} primitive type 2 {axis}plane {at:e}"
            ));
        }
        // Solid cylinders along z (the soil grains): LIGGGHTS' primitive cylinder, plus its
        // periodic images near a periodic side, where dem-solver takes the nearest image of
        // the axis.
        for (i, c) in dem.cylinders.iter().enumerate() {
            for (j, [cx, cy]) in cylinder_images(c.center_m, c.radius_m + d, &scene.domain)
                .into_iter()
                .enumerate()
            {
                push(format!(
                    "fix cylinder{i}_{j} all wall/gran {wall_model} primitive type 2 zcylinder {:e} {cx:e} {cy:e}",
                    c.radius_m
                ));
            }
        }
    } else if !dem.planes.is_empty() || !dem.cylinders.is_empty() {
        // As dem-solver: walls act through the contact material only.
        tracing::warn!(
            "dem.planes without dem.material: the walls exert no force (as in dem-solver)"
        );
    }

    // The fluid's part of each atom, written from Rust before each `run` (FLUID_COLUMNS):
    // "interval": the received force F (drag plus pressure-gradient force), held; "substep":
    // u, K_D and the pressure-gradient force F_p, giving K_D (u - v) + F_p at every step
    // from the atom's velocity then (the half-step one, as dem-solver's force pass).
    push(format!(
        "fix {FLUID_FORCE_FIX} all property/atom fluidForce vector no no no 0. 0. 0. 0. 0. 0. 0."
    ));
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        let expr = match scene.coupling.drag_update {
            DragUpdate::Interval => format!("f_{FLUID_FORCE_FIX}[{}]", k + 1),
            DragUpdate::Substep => format!(
                "f_{FLUID_FORCE_FIX}[4]*(f_{FLUID_FORCE_FIX}[{}]-v{axis})+f_{FLUID_FORCE_FIX}[{}]",
                k + 1,
                k + 5
            ),
            DragUpdate::Exponential => unreachable!("refused by check_supported"),
        };
        push(format!("variable fluid_f{axis} atom {expr}"));
    }
    push("fix fluid_drag all addforce v_fluid_fx v_fluid_fy v_fluid_fz".into());
    if has_open_side(scene) {
        // Atoms removed through an open side are parked here (`crate::insertion`): no pair
        // with them, no force on them (this fix comes after every force fix), no motion.
        push(format!("group {GONE_GROUP} id 0"));
        push(format!("neigh_modify exclude group {GONE_GROUP} all"));
        push(format!("fix park {GONE_GROUP} freeze"));
    }
    push("fix integrate all nve/sphere".into());
    // Lost atoms are reported by the engine (naming the particle), not by LIGGGHTS' abort.
    push("thermo 1000000000".into());
    push("thermo_modify lost ignore".into());

    Ok(LiggghtsInput {
        commands: c,
        atoms: atoms.map(|text| (atoms_file.to_owned(), text)),
        reduced_gravity_m_s2: g,
    })
}

/// The data file of the scene's initial particles in the box `lo`..`hi` (LIGGGHTS 3.8's
/// `read_data`, atom style granular), `None` when there are none. Ids 1..=N in scene order:
/// protocol id = LIGGGHTS id - 1, as dem-solver numbers them. Each number is written in the
/// shortest form that reads back as the same double, as the commands write theirs.
fn initial_atoms(scene: &Scene, lo: [f64; 3], hi: [f64; 3]) -> Option<String> {
    use std::fmt::Write as _;
    let p = &scene.particles;
    if p.positions_m.is_empty() {
        return None;
    }
    let periods = scene.domain.as_ref().map_or([None; 3], |dom| dom.periods());
    // Into the periodic box, as dem-solver's first drift puts them; a particle beyond a
    // closed side is left out, and the engine names it when it finds the atom missing
    // (`EngineError::OutsideBox`), as LIGGGHTS creates no atom there.
    let inside: Vec<(usize, [f64; 3])> = p
        .positions_m
        .iter()
        .map(|x| {
            core::array::from_fn(|k| match periods[k] {
                Some(per) if x[k] < lo[k] || x[k] >= lo[k] + per => {
                    x[k] - per * ((x[k] - lo[k]) / per).floor()
                }
                _ => x[k],
            })
        })
        .enumerate()
        .filter(|(_, x): &(usize, [f64; 3])| (0..3).all(|k| lo[k] <= x[k] && x[k] <= hi[k]))
        .collect();
    let mut t = String::with_capacity(96 * p.positions_m.len());
    let _ = writeln!(t, "the scene's initial particles (liggghts-engine)\n");
    let _ = writeln!(t, "{} atoms\n2 atom types\n", inside.len());
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        let _ = writeln!(t, "{:e} {:e} {axis}lo {axis}hi", lo[k], hi[k]);
    }
    let _ = writeln!(t, "\nAtoms\n");
    for (i, x) in &inside {
        let _ = writeln!(
            t,
            "{} 1 {:e} {:e} {:e} {:e} {:e}",
            i + 1,
            p.diameter_m,
            p.density_kg_m3,
            x[0],
            x[1],
            x[2]
        );
    }
    // Per-particle initial velocities (`particles.velocities_m_s`); initial spins are
    // refused in `check_supported`.
    if let Some(velocities) = &p.velocities_m_s {
        let _ = writeln!(t, "\nVelocities\n");
        for (i, _) in &inside {
            let v = velocities[*i];
            let _ = writeln!(t, "{} {:e} {:e} {:e} 0e0 0e0 0e0", i + 1, v[0], v[1], v[2]);
        }
    }
    Some(t)
}

/// Whether the scene removes particles through an open side (`dem.outlet_x_m`,
/// `dem.inlet_x_m`).
pub fn has_open_side(scene: &Scene) -> bool {
    scene.dem.outlet_x_m.is_some() || scene.dem.inlet_x_m.is_some()
}

/// The grid of `ranks` sub-domains (`processors px py pz`): LIGGGHTS' rule, the grid whose
/// sub-domains have the least surface (ghost atoms to exchange), applied to the particles'
/// starting bounding box (grown by a diameter) rather than to the whole box, and splitting no
/// axis along which the particles span less than half of the box: LIGGGHTS cuts the box
/// evenly, so a cut through empty space (the fluid above a bed) gives a rank no particles.
/// When every grid would cut such an axis, the least-surface grid of the bounding box is
/// taken (correct, only less balanced). One rank: `1 1 1`.
pub fn processor_grid(
    ranks: usize,
    positions: &[[f64; 3]],
    diameter_m: f64,
    lo: [f64; 3],
    hi: [f64; 3],
) -> [usize; 3] {
    let ranks = ranks.max(1);
    let mut extent = [0.0f64; 3];
    for k in 0..3 {
        let (a, b) = positions
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x[k]), b.max(x[k]))
            });
        let box_k = hi[k] - lo[k];
        extent[k] = if a <= b {
            (b - a + diameter_m).min(box_k)
        } else {
            box_k
        };
    }
    let splittable: [bool; 3] = core::array::from_fn(|k| extent[k] >= 0.5 * (hi[k] - lo[k]));
    let mut best: Option<(bool, f64, [usize; 3])> = None;
    for px in (1..=ranks).rev().filter(|p| ranks.is_multiple_of(*p)) {
        for py in (1..=ranks / px)
            .rev()
            .filter(|p| (ranks / px).is_multiple_of(*p))
        {
            let grid = [px, py, ranks / px / py];
            let s: [f64; 3] = core::array::from_fn(|k| extent[k] / grid[k] as f64);
            let area = s[0] * s[1] + s[1] * s[2] + s[0] * s[2];
            let allowed = (0..3).all(|k| grid[k] == 1 || splittable[k]);
            // Allowed grids first, then the least surface; of equals, the one cutting x most.
            let better = match best {
                None => true,
                Some((ok, a, _)) => (allowed && !ok) || (allowed == ok && area < a * (1.0 - 1e-12)),
            };
            if better {
                best = Some((allowed, area, grid));
            }
        }
    }
    best.map_or([1, 1, 1], |b| b.2)
}

/// Axis positions of a z cylinder and of each periodic image whose surface comes within
/// `reach_m` (cylinder radius plus a particle diameter) of the box, along periodic x and y.
pub fn cylinder_images(
    center: [f64; 2],
    reach_m: f64,
    domain: &Option<cfddem_scene::DomainSection>,
) -> Vec<[f64; 2]> {
    let Some(dom) = domain else {
        return vec![center];
    };
    let periods = dom.periods();
    let shifts = |k: usize| -> Vec<f64> {
        match periods[k] {
            Some(per) => [-per, 0.0, per]
                .into_iter()
                .filter(|s| {
                    let c = center[k] + s;
                    c + reach_m > dom.min_m[k] && c - reach_m < dom.max_m[k]
                })
                .collect(),
            None => vec![0.0],
        }
    };
    let (sx, sy) = (shifts(0), shifts(1));
    let mut out = vec![center];
    for &dx in &sx {
        for &dy in &sy {
            if (dx, dy) != (0.0, 0.0) {
                out.push([center[0] + dx, center[1] + dy]);
            }
        }
    }
    out
}

/// The SJKR cohesion energy densities (particles, walls), J/m^3, of the scene's material for
/// particles of diameter `diameter_m` (`crate::cohesion`): 0 where the scene has none.
pub fn cohesion_energy_densities(m: &MaterialSection, diameter_m: f64) -> (f64, f64) {
    let pair = if m.normal_model() == NormalModel::Jkr {
        let e_star = cohesion::effective_modulus_pa(youngs_modulus_pa(m), m.poisson_ratio);
        cohesion::sjkr_energy_density(m.surface_energy_j_m2, e_star, 0.25 * diameter_m)
    } else {
        0.0
    };
    let wall = if m.wall_cohesion_model() == WallCohesionModel::Linear {
        cohesion::sjkr_wall_energy_density(m.wall_cohesion_j_m3)
    } else {
        0.0
    };
    (pair, wall)
}

/// Young's modulus E = 2 G (1 + nu) of the particles, Pa (the scene gives G, LIGGGHTS takes E).
pub fn youngs_modulus_pa(m: &MaterialSection) -> f64 {
    2.0 * m.shear_modulus_pa * (1.0 + m.poisson_ratio)
}

/// `("x" | "y" | "z", coordinate)` of a plane whose normal lies along one axis.
fn axis_plane(w: &PlaneWall) -> Option<(&'static str, f64)> {
    let n = w.normal;
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len.is_nan() || len <= 0.0 {
        return None;
    }
    let k = (0..3).find(|&k| n[k].abs() / len > 1.0 - 1e-12)?;
    Some((["x", "y", "z"][k], w.point_m[k]))
}

/// Rayleigh time step of a sphere, s: T_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766) (Ning &
/// Thornton's fit, as `dem-solver`'s `rayleigh_time_step_s`, so both refuse the same scenes).
pub fn rayleigh_time_step_s(radius_m: f64, density: f64, m: &MaterialSection) -> f64 {
    core::f64::consts::PI * radius_m * (density / m.shear_modulus_pa).sqrt()
        / (0.1631 * m.poisson_ratio + 0.8766)
}

fn check_supported(
    scene: &Scene,
    refuse: &dyn Fn(&str, String, &str) -> SceneRefusal,
) -> Result<(), SceneRefusal> {
    let dem = &scene.dem;
    if scene.coupling.drag_update == DragUpdate::Exponential {
        // `fix addforce` adds the drag as an explicit force; the exact relaxation of
        // dem-solver's half kicks (docs/COUPLING.md) is not mapped onto LIGGGHTS.
        return Err(refuse(
            "coupling.drag_update",
            "\"exponential\"".into(),
            "LIGGGHTS applies the drag as an explicit force; set \"substep\" or \"interval\", or run this scene with dem-solver",
        ));
    }
    if let Some(key) = scene.beyond_one_particle_type() {
        // The input script maps one particle type (type 1) with one diameter and density, and
        // one wall type (type 2): the materials and sizes of dem-solver are not mapped.
        return Err(refuse(
            key,
            "(given)".into(),
            "liggghts-engine maps one particle type with one particles.diameter_m and one [dem.material]; run scenes with several materials or diameters with dem-solver",
        ));
    }
    if scene.is_dry() {
        // This engine is driven by its fluid peer's messages and has no loop of its own.
        return Err(refuse(
            "fluid",
            "(absent)".into(),
            "liggghts-engine runs only coupled to a fluid engine; run a dry scene (no [fluid]) with dem-solver, which runs it alone",
        ));
    }
    if let Some(w) = &scene.particles.angular_velocities_rad_s {
        // LIGGGHTS 3.8's `set` has no angular-velocity keyword ("Illegal set command").
        return Err(refuse(
            "particles.angular_velocities_rad_s",
            format!("{} entries", w.len()),
            "LIGGGHTS 3.8 cannot set an atom's angular velocity; run this scene with dem-solver",
        ));
    }
    if let Some(m) = &dem.material {
        if scene.particles.positions_m.is_empty()
            && insertion::Insertion::from_scene(scene).is_none()
        {
            // LIGGGHTS' granular models read their material per atom type at set-up and stop
            // ("Atom types must start from 1") when there is no atom.
            return Err(refuse(
                "particles.positions_m",
                "[]".into(),
                "LIGGGHTS cannot set up granular contacts without particles, and this scene inserts none; give the starting particles",
            ));
        }
        let checks = [
            (
                "dem.material.shear_modulus_pa",
                m.shear_modulus_pa,
                m.shear_modulus_pa.is_finite() && m.shear_modulus_pa > 0.0,
                "must be finite and > 0",
            ),
            (
                "dem.material.poisson_ratio",
                m.poisson_ratio,
                m.poisson_ratio > -1.0 && m.poisson_ratio <= 0.5,
                "must lie in (-1, 0.5]",
            ),
            (
                "dem.material.restitution",
                m.restitution,
                m.restitution > 0.0 && m.restitution <= 1.0,
                "must lie in (0, 1]",
            ),
            (
                "dem.material.friction",
                m.friction,
                m.friction.is_finite() && m.friction >= 0.0,
                "must be finite and >= 0",
            ),
        ];
        for (key, value, ok, rule) in checks {
            if !ok {
                return Err(refuse(key, format!("{value}"), rule));
            }
        }
        let radius = 0.5 * scene.particles.diameter_m;
        let rayleigh = rayleigh_time_step_s(radius, scene.particles.density_kg_m3, m);
        let dt = scene.coupling.dt_dem_s;
        if dt > rayleigh && !dem.allow_dt_above_rayleigh {
            return Err(refuse(
                "coupling.dt_dem_s",
                format!("{dt:e}"),
                &format!(
                    "{:.1} % of the Rayleigh time step {rayleigh:e} s: contacts would be unstable; reduce it (or set dem.allow_dt_above_rayleigh = true)",
                    100.0 * dt / rayleigh
                ),
            ));
        }
    }
    for (i, w) in dem.planes.iter().enumerate() {
        if axis_plane(w).is_none() {
            return Err(refuse(
                &format!("dem.planes[{i}].normal"),
                format!("{:?}", w.normal),
                "liggghts-engine maps planes onto LIGGGHTS primitive walls, which are normal to x, y or z only",
            ));
        }
    }
    if has_open_side(scene) && scene.domain.as_ref().is_some_and(|dom| dom.periodic[0]) {
        // dem-solver removes at an open side of a periodic x too; the widened box and the
        // parking are only mapped for a non-periodic x.
        return Err(refuse(
            "dem.outlet_x_m",
            format!("{:?}", dem.outlet_x_m.or(dem.inlet_x_m)),
            "an open side along a periodic x is not mapped onto LIGGGHTS; make x non-periodic (or use dem-solver)",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_processor_grid_splits_where_the_particles_are() {
        // A bed 200 um wide and 40 um high in a box 1 mm high (cases/engines/settling-bed.toml):
        // never cut along z, where the box is mostly water.
        let bed: Vec<[f64; 3]> = (0..10)
            .flat_map(|i| (0..3).map(move |j| [i as f64 * 2e-5, i as f64 * 2e-5, j as f64 * 2e-5]))
            .collect();
        let (lo, hi) = ([0.0; 3], [2.15e-4, 2.15e-4, 1e-3]);
        assert_eq!(processor_grid(1, &bed, 2e-5, lo, hi), [1, 1, 1]);
        assert_eq!(processor_grid(2, &bed, 2e-5, lo, hi), [2, 1, 1]);
        assert_eq!(processor_grid(4, &bed, 2e-5, lo, hi), [2, 2, 1]);
        assert_eq!(processor_grid(3, &bed, 2e-5, lo, hi), [3, 1, 1]);
        // A column filling a tall box is cut along its height.
        let column: Vec<[f64; 3]> = (0..50).map(|j| [1e-5, 1e-5, j as f64 * 2e-5]).collect();
        let hi = [2e-5, 2e-5, 1e-3];
        assert_eq!(processor_grid(2, &column, 2e-5, lo, hi), [1, 1, 2]);
        // One particle: no axis is filled; the least surface of its own box.
        assert_eq!(
            processor_grid(2, &[[0.5, 0.5, 0.5]], 0.1, [0.0; 3], [1.0; 3]),
            [2, 1, 1]
        );
        assert_eq!(
            processor_grid(7, &[], 0.1, [0.0; 3], [1.0, 1.0, 9.0]),
            [1, 1, 7]
        );
    }

    const BED: &str = r#"
[run]
name = "t"
end_time_s = 1e-5
[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100
[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001
[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 2
positions_m = [[0.0, 0.0, 1e-5], [3e-5, 0.0, 1e-5]]
[domain]
min_m = [-1e-4, -1e-4, 0.0]
max_m = [1e-4, 1e-4, 1e-3]
periodic = [true, true, false]
[dem.material]
shear_modulus_pa = 1e7
poisson_ratio = 0.25
restitution = 0.55
friction = 0.8
[[dem.planes]]
point_m = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
"#;

    fn scene(extra: &str) -> Scene {
        Scene::parse(&format!("{BED}{extra}"), Path::new("t.toml")).unwrap()
    }

    /// The paper's particles: E = 2 G (1 + nu) = 2.5e7 Pa, buoyancy-reduced gravity 6.0417.
    #[test]
    fn maps_the_papers_material_and_gravity() {
        let input = build(&scene(""), Path::new("t.toml"), Path::new("atoms.data")).unwrap();
        let all = input.commands.join("\n");
        assert!(
            all.contains("youngsModulus peratomtype 2.5e7 2.5e16"),
            "{all}"
        );
        assert!(all.contains("boundary p p f"));
        assert!(all.contains("primitive type 2 zplane 0e0"), "{all}");
        assert!((input.reduced_gravity_m_s2[2] + 6.041650757692308).abs() < 1e-12);
        assert!(all.contains("read_data \"atoms.data\""), "{all}");
        assert!(!all.contains("create_box"), "{all}");
    }

    /// The data file holds the box and every particle as id, type, diameter, density and
    /// position, each number as the scene has it (the shortest form that reads back as the
    /// same double); a particle on the far side of the periodic x is wrapped into the box, as
    /// dem-solver's first drift puts it, and one below the floor is left out, for the engine to
    /// name; the per-particle velocities follow. (A scene that starts empty gets an empty box:
    /// `tests/insertion.rs` runs one.)
    #[test]
    fn the_initial_particles_go_to_one_data_file() {
        let s = Scene::parse(
            &BED.replace(
                "capacity = 2\npositions_m = [[0.0, 0.0, 1e-5], [3e-5, 0.0, 1e-5]]",
                "capacity = 3\npositions_m = [[0.1234567890123e-5, 0.0, 1e-5], \
                 [1.5e-4, 0.0, 1e-5], [0.0, 0.0, -1e-5]]\n\
                 velocities_m_s = [[1e-3, 0.0, 0.0], [0.0, 2e-3, 0.0], [0.0, 0.0, 3e-3]]",
            ),
            Path::new("t.toml"),
        )
        .unwrap();
        let input = build(&s, Path::new("t.toml"), Path::new("dir/atoms.data")).unwrap();
        let (file, text) = input.atoms.clone().unwrap();
        assert_eq!(file, Path::new("dir/atoms.data"));
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines.contains(&"2 atoms"), "{text}");
        assert!(lines.contains(&"2 atom types"), "{text}");
        assert!(lines.contains(&"-1e-4 1e-4 xlo xhi"), "{text}");
        assert!(lines.contains(&"0e0 1e-3 zlo zhi"), "{text}");
        assert!(
            lines.contains(&"1 1 2e-5 2.6e3 1.234567890123e-6 0e0 1e-5"),
            "{text}"
        );
        // 1.5e-4 - 2e-4, to the rounding of the wrap (the same as before the data file).
        let wrapped = 1.5e-4 - 2e-4 * ((1.5e-4f64 + 1e-4) / 2e-4).floor();
        assert!(
            lines.contains(&format!("2 1 2e-5 2.6e3 {wrapped:e} 0e0 1e-5").as_str()),
            "{text}"
        );
        assert!(!lines.iter().any(|l| l.starts_with("3 ")), "{text}");
        assert!(lines.contains(&"1 1e-3 0e0 0e0 0e0 0e0 0e0"), "{text}");
        assert!(lines.contains(&"2 0e0 2e-3 0e0 0e0 0e0 0e0"), "{text}");
        assert!(!input.commands.iter().any(|c| c.starts_with("velocity all")));
    }

    /// A cylinder on the periodic corner also acts from x = L and y = L (dem-solver's nearest
    /// image of the axis).
    #[test]
    fn cylinders_get_their_periodic_images() {
        let s = scene("[[dem.cylinders]]\ncenter_m = [-1e-4, -1e-4]\nradius_m = 1e-5\n");
        let images = cylinder_images([-1e-4, -1e-4], 3e-5, &s.domain);
        assert_eq!(images.len(), 4, "{images:?}");
        assert!(images.contains(&[1e-4, 1e-4]), "{images:?}");
        assert_eq!(cylinder_images([0.0, 0.0], 3e-5, &None), vec![[0.0, 0.0]]);
        assert_eq!(
            cylinder_images([0.0, 0.0], 3e-5, &s.domain),
            vec![[0.0, 0.0]]
        );
        let all = build(&s, Path::new("t.toml"), Path::new("atoms.data"))
            .unwrap()
            .commands
            .join("\n");
        assert!(
            all.contains("primitive type 2 zcylinder 1e-5 -1e-4 -1e-4"),
            "{all}"
        );
    }

    /// A dry scene (no [fluid]) is refused in one line naming dem-solver, which runs it alone.
    #[test]
    fn refuses_a_dry_scene_naming_the_engine_that_runs_it() {
        let dry = BED
            .replace("dt_fluid_s = 1e-5\n", "")
            .replace("substeps = 100\n", "")
            .replace(
                "[fluid]\ndensity_kg_m3 = 998.2\nviscosity_pa_s = 0.001\n",
                "",
            );
        let s = Scene::parse(&dry, Path::new("t.toml")).unwrap();
        let e = build(&s, Path::new("t.toml"), Path::new("atoms.data"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("t.toml: `fluid` = (absent): ")
                && e.contains("dem-solver")
                && !e.contains('\n'),
            "{e}"
        );
    }

    #[test]
    fn refuses_what_liggghts_here_lacks_naming_the_key() {
        let cases = [(
            "[[dem.planes]]\npoint_m = [0.0, 0.0, 0.0]\nnormal = [1.0, 1.0, 0.0]\n",
            "dem.planes[1].normal",
        )];
        for (extra, key) in cases {
            let e = build(&scene(extra), Path::new("t.toml"), Path::new("atoms.data")).unwrap_err();
            assert_eq!(e.key, key, "{e}");
        }
        // A charge is no longer refused: rank 0 computes it (crate::coulomb).
        let charged = scene("[dem.coulomb]\ncharge_c = 1e-15\ncutoff_m = 1e-4\n");
        assert!(build(&charged, Path::new("t.toml"), Path::new("atoms.data")).is_ok());
        // Initial spins are refused; initial velocities per particle become `set atom`.
        let positions = "positions_m = [[0.0, 0.0, 1e-5], [3e-5, 0.0, 1e-5]]";
        // Several materials or diameters: refused naming the key.
        let hard = "[[dem.materials]]\nname = \"hard\"\nshear_modulus_pa = 4e7\npoisson_ratio = 0.3\ndensity_kg_m3 = 7800\n";
        for (key, text) in [
            ("dem.materials", format!("{BED}{hard}")),
            (
                "particles.diameters_m",
                BED.replace(
                    positions,
                    &format!("{positions}\ndiameters_m = [20e-6, 10e-6]"),
                ),
            ),
        ] {
            let e = build(
                &Scene::parse(&text, Path::new("t.toml")).unwrap(),
                Path::new("t.toml"),
                Path::new("atoms.data"),
            )
            .unwrap_err();
            assert_eq!(e.key, key, "{e}");
        }
        let spins = BED.replace(
            positions,
            &format!("{positions}\nangular_velocities_rad_s = [[0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]"),
        );
        let e = build(
            &Scene::parse(&spins, Path::new("t.toml")).unwrap(),
            Path::new("t.toml"),
            Path::new("atoms.data"),
        )
        .unwrap_err();
        assert_eq!(e.key, "particles.angular_velocities_rad_s", "{e}");
        let velocities = BED.replace(
            positions,
            &format!("{positions}\nvelocities_m_s = [[0.0, 0.0, -0.1], [0.2, 0.0, 0.0]]"),
        );
        let input = build(
            &Scene::parse(&velocities, Path::new("t.toml")).unwrap(),
            Path::new("t.toml"),
            Path::new("atoms.data"),
        )
        .unwrap();
        let (_, atoms) = input.atoms.unwrap();
        assert!(
            atoms.lines().any(|l| l == "2 2e-1 0e0 0e0 0e0 0e0 0e0"),
            "{atoms}"
        );
        let jkr = BED.replace(
            "friction = 0.8",
            "friction = 0.8\nsurface_energy_j_m2 = 0.01",
        );
        let all = build(
            &Scene::parse(&jkr, Path::new("t.toml")).unwrap(),
            Path::new("t.toml"),
            Path::new("atoms.data"),
        )
        .unwrap()
        .commands
        .join("\n");
        assert!(
            all.contains("cohesionEnergyDensity peratomtypepair 2 ")
                && all.contains("pair_style gran model hertz tangential history cohesion sjkr")
                && !all.contains("wall/gran model hertz tangential history cohesion"),
            "{all}"
        );
        let exponential = BED.replace("substeps = ", "drag_update = \"exponential\"\nsubsteps = ");
        let e = build(
            &Scene::parse(&exponential, Path::new("t.toml")).unwrap(),
            Path::new("t.toml"),
            Path::new("atoms.data"),
        )
        .unwrap_err();
        assert_eq!(e.key, "coupling.drag_update", "{e}");
        let empty = BED.replace(
            "positions_m = [[0.0, 0.0, 1e-5], [3e-5, 0.0, 1e-5]]",
            "positions_m = []",
        );
        let e = build(
            &Scene::parse(&empty, Path::new("t.toml")).unwrap(),
            Path::new("t.toml"),
            Path::new("atoms.data"),
        )
        .unwrap_err();
        assert_eq!(e.key, "particles.positions_m");
        let substep = BED.replace(
            "substeps = 100",
            "substeps = 100\ndrag_update = \"substep\"",
        );
        let input = build(
            &Scene::parse(&substep, Path::new("t.toml")).unwrap(),
            Path::new("t.toml"),
            Path::new("atoms.data"),
        )
        .unwrap();
        assert!(input.commands.iter().any(|c| c
            == "variable fluid_fz atom f_fluid_force[4]*(f_fluid_force[3]-vz)+f_fluid_force[7]"));
    }
}
