//! Validation of a parsed scene: every value checked, every refusal naming the file, key and
//! value.

use crate::ranges::{value_range, Bound};
use crate::{
    CouplingMode, FluidBoundary, FluidObstacle, FluidSolverKind, NormalModel, Outcome,
    PrescribedFlow, Scene, SceneError, SizeDistribution, WallCohesionModel, MAX_COUPLING_STEPS,
};
use std::path::Path;

impl Scene {
    pub(crate) fn validate(&self, path: &Path) -> Result<(), SceneError> {
        let check = Check { path };
        let c = &self.coupling;
        let name = &self.run.name;
        let name_ok = name.len() <= 64
            && name
                .bytes()
                .next()
                .is_some_and(|b| b.is_ascii_alphanumeric())
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b"-_.".contains(&b));
        if !name_ok {
            return Err(check.invalid(
                "run.name",
                format!("{name:?}"),
                "must be 1-64 characters from A-Z a-z 0-9 - _ . starting with a letter or digit (it names the output folder results/<run.name> and the run id)",
            ));
        }
        check.range("run.end_time_s", self.run.end_time_s)?;
        check.finite3("run.gravity_m_s2", &self.run.gravity_m_s2)?;
        let g = self.run.gravity_m_s2;
        check.range(
            "run.gravity_m_s2",
            (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt(),
        )?;
        check.range("coupling.dt_fluid_s", c.dt_fluid_s)?;
        check.range("coupling.dt_dem_s", c.dt_dem_s)?;
        check.count("coupling.substeps", c.substeps)?;
        let implied = c.substeps as f64 * c.dt_dem_s;
        if (implied - c.dt_fluid_s).abs() > 1e-9 * c.dt_fluid_s {
            return Err(check.invalid(
                "coupling.dt_fluid_s",
                c.dt_fluid_s,
                &format!(
                    "must equal coupling.substeps * coupling.dt_dem_s = {} * {} = {}",
                    c.substeps,
                    c.dt_dem_s,
                    coupling_protocol::handshake::short(implied)
                ),
            ));
        }
        let steps = self.run.end_time_s / c.dt_fluid_s;
        if steps > MAX_COUPLING_STEPS {
            return Err(check.invalid(
                "run.end_time_s",
                self.run.end_time_s,
                &format!(
                    "is {steps:.3e} coupling steps of coupling.dt_fluid_s = {}; a run may have at most {MAX_COUPLING_STEPS:e} (shorten the run or raise the step)",
                    coupling_protocol::handshake::short(c.dt_fluid_s)
                ),
            ));
        }
        if (steps - steps.round()).abs() > 1e-6 || steps.round() < 1.0 {
            return Err(check.invalid(
                "run.end_time_s",
                self.run.end_time_s,
                &format!(
                    "must be a whole number (>= 1) of fluid steps of {} s",
                    c.dt_fluid_s
                ),
            ));
        }
        if c.mode == Some(CouplingMode::TwoWay) && !self.fluid_can_take_feedback() {
            return Err(check.invalid(
                "coupling.mode",
                "\"two-way\"",
                "needs fluid.solver = \"finite-volume\" with fluid.finite_volume.mode = \"transient\" (a prescribed or frozen flow cannot feel the particles); set coupling.mode = \"one-way\"",
            ));
        }
        if let Some(w) = c.mapping_half_width_m {
            check.range("coupling.mapping_half_width_m", w)?;
        }
        check.range("coupling.min_fluid_fraction", c.min_fluid_fraction)?;
        check.range(
            "coupling.fluid_fraction_tolerance",
            c.fluid_fraction_tolerance,
        )?;
        check.range("coupling.timeout_s", c.timeout_s)?;
        check.range("coupling.connect_timeout_s", c.connect_timeout_s)?;
        if let Some(fluid) = &self.fluid {
            check.range("fluid.density_kg_m3", fluid.density_kg_m3)?;
            check.range("fluid.viscosity_pa_s", fluid.viscosity_pa_s)?;
            match &fluid.flow {
                PrescribedFlow::Uniform { velocity_m_s } => {
                    check.finite3("fluid.flow.velocity_m_s", velocity_m_s)?
                }
                PrescribedFlow::Shear { rate_1_s, z0_m } => {
                    check.finite("fluid.flow.rate_1_s", *rate_1_s)?;
                    check.finite("fluid.flow.z0_m", *z0_m)?;
                }
            }
        } else {
            // A dry scene's [coupling] is checked on its table (scene/src/dry.rs); what else
            // needs a fluid is refused here.
            let o = &self.output;
            for (key, on) in [
                ("output.record_exchange", o.record_exchange),
                ("output.settling_figure", o.settling_figure),
            ] {
                if on {
                    return Err(check.invalid(
                        key,
                        true,
                        "needs a fluid, and the scene has no [fluid] section (a dry scene runs the DEM alone, with no exchange to record or drag to compare): remove the key, or add [fluid]",
                    ));
                }
            }
        }
        let p = &self.particles;
        check.range("particles.diameter_m", p.diameter_m)?;
        check.range("particles.density_kg_m3", p.density_kg_m3)?;
        check.count("particles.capacity", p.capacity)?;
        if p.positions_m.len() as u64 > p.capacity {
            return Err(check.invalid(
                "particles.capacity",
                p.capacity,
                &format!(
                    "is smaller than the {} initial positions",
                    p.positions_m.len()
                ),
            ));
        }
        for (i, x) in p.positions_m.iter().enumerate() {
            check.finite3(&format!("particles.positions_m[{i}]"), x)?;
        }
        check.finite3("particles.initial_velocity_m_s", &p.initial_velocity_m_s)?;
        let per_particle = [
            ("particles.velocities_m_s", &p.velocities_m_s),
            (
                "particles.angular_velocities_rad_s",
                &p.angular_velocities_rad_s,
            ),
        ];
        for (key, values) in per_particle {
            let Some(values) = values else { continue };
            if values.len() != p.positions_m.len() {
                return Err(check.invalid(
                    key,
                    match values.len() {
                        1 => "1 entry".to_owned(),
                        n => format!("{n} entries"),
                    },
                    &format!(
                        "must have one entry per particles.positions_m ({})",
                        p.positions_m.len()
                    ),
                ));
            }
            for (i, v) in values.iter().enumerate() {
                check.finite3(&format!("{key}[{i}]"), v)?;
            }
        }
        let count = |key: &str, len: usize| -> Result<(), SceneError> {
            if len == p.positions_m.len() {
                return Ok(());
            }
            Err(check.invalid(
                key,
                match len {
                    1 => "1 entry".to_owned(),
                    n => format!("{n} entries"),
                },
                &format!(
                    "must have one entry per particles.positions_m ({})",
                    p.positions_m.len()
                ),
            ))
        };
        if let Some(d) = &p.diameters_m {
            count("particles.diameters_m", d.len())?;
            for (i, &d) in d.iter().enumerate() {
                check.range_as(
                    &format!("particles.diameters_m[{i}]"),
                    "particles.diameters_m",
                    d,
                )?;
            }
        }
        if let Some(m) = &p.materials {
            count("particles.materials", m.len())?;
        }
        if p.velocities_m_s.is_some() && p.initial_velocity_m_s != [0.0; 3] {
            return Err(check.invalid(
                "particles.initial_velocity_m_s",
                format!("{:?}", p.initial_velocity_m_s),
                "is ignored when particles.velocities_m_s gives every particle's velocity; remove one of the two",
            ));
        }
        self.validate_dem(&check)?;
        self.validate_fluid(&check)?;
        if let Some(v) = self.output.snapshot_interval_s {
            check.range("output.snapshot_interval_s", v)?;
        }
        check.range("output.interval_s", self.output.interval_s)?;
        let every = self.output.checkpoint_interval_s;
        check.range("output.checkpoint_interval_s", every)?;
        let steps = every / c.dt_fluid_s;
        if every > 0.0 && ((steps - steps.round()).abs() > 1e-6 || steps.round() < 1.0) {
            return Err(check.invalid(
                "output.checkpoint_interval_s",
                every,
                &format!(
                    "must be a whole number (>= 1) of coupling steps of {} s (0: no checkpoints)",
                    c.dt_fluid_s
                ),
            ));
        }
        self.validate_expect(&check)?;
        Ok(())
    }
}

impl Scene {
    fn validate_dem(&self, check: &Check) -> Result<(), SceneError> {
        // The largest particle, initial or inserted (a size distribution's bound included):
        // the contact range of the Coulomb check and the reach of the overlap sweep.
        let radius = 0.5 * self.diameter_range_m().1;
        check.range("dem.max_overlap_fraction", self.dem.max_overlap_fraction)?;
        if let Some(d) = &self.domain {
            check.finite3("domain.min_m", &d.min_m)?;
            check.finite3("domain.max_m", &d.max_m)?;
            for k in 0..3 {
                if d.max_m[k] <= d.min_m[k] {
                    return Err(check.invalid(
                        "domain.max_m",
                        format!("{:?}", d.max_m),
                        "must exceed domain.min_m on every axis",
                    ));
                }
            }
        }
        let dem = &self.dem;
        if let Some(m) = &dem.material {
            check.range("dem.material.shear_modulus_pa", m.shear_modulus_pa)?;
            check.range("dem.material.poisson_ratio", m.poisson_ratio)?;
            check.range("dem.material.restitution", m.restitution)?;
            check.range("dem.material.friction", m.friction)?;
            check.range("dem.material.surface_energy_j_m2", m.surface_energy_j_m2)?;
            check.range("dem.material.wall_cohesion_j_m3", m.wall_cohesion_j_m3)?;
            // A named model must agree with the values it reads: a law named but switched off
            // by its value (or a value the named law would ignore) is a scene mistake. With
            // further materials, the values of every pair (`validate_materials`).
            let one_material = dem.materials.is_empty() && dem.pairs.is_empty();
            match (m.normal_model, m.surface_energy_j_m2 > 0.0) {
                _ if !one_material => {}
                (Some(NormalModel::Jkr), false) => {
                    return Err(check.invalid(
                        "dem.material.surface_energy_j_m2",
                        m.surface_energy_j_m2,
                        "must be > 0 with dem.material.normal_model = \"jkr\" (or name \"hertz\")",
                    ))
                }
                (Some(NormalModel::Hertz), true) => {
                    return Err(check.invalid(
                        "dem.material.surface_energy_j_m2",
                        m.surface_energy_j_m2,
                        "is ignored by dem.material.normal_model = \"hertz\": set it to 0, or name \"jkr\"",
                    ))
                }
                _ => {}
            }
            match (m.wall_cohesion_model, m.wall_cohesion_j_m3 > 0.0) {
                _ if !one_material => {}
                (Some(WallCohesionModel::Linear), false) => {
                    return Err(check.invalid(
                        "dem.material.wall_cohesion_j_m3",
                        m.wall_cohesion_j_m3,
                        "must be > 0 with dem.material.wall_cohesion_model = \"linear\" (or name \"none\")",
                    ))
                }
                (Some(WallCohesionModel::None), true) => {
                    return Err(check.invalid(
                        "dem.material.wall_cohesion_j_m3",
                        m.wall_cohesion_j_m3,
                        "is ignored by dem.material.wall_cohesion_model = \"none\": set it to 0, or name \"linear\"",
                    ))
                }
                _ => {}
            }
        }
        self.validate_materials(check)?;
        for (i, w) in dem.planes.iter().enumerate() {
            check.finite3(&format!("dem.planes[{i}].point_m"), &w.point_m)?;
            let n = w.normal;
            if !((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() > 0.0) {
                return Err(check.invalid(
                    &format!("dem.planes[{i}].normal"),
                    format!("{n:?}"),
                    "must be a non-zero vector",
                ));
            }
        }
        for (i, c) in dem.cylinders.iter().enumerate() {
            check.range(&format!("dem.cylinders[{i}].radius_m"), c.radius_m)?;
            if let Some(d) = &self.domain {
                for k in 0..2 {
                    let inside = c.center_m[k] >= d.min_m[k] && c.center_m[k] <= d.max_m[k];
                    if !inside {
                        return Err(check.invalid(
                            &format!("dem.cylinders[{i}].center_m"),
                            format!("{:?}", c.center_m),
                            "lies outside the domain",
                        ));
                    }
                }
            }
        }
        if let (Some(inlet), Some(outlet)) = (dem.inlet_x_m, dem.outlet_x_m) {
            if !(inlet < outlet) {
                return Err(check.invalid(
                    "dem.inlet_x_m",
                    inlet,
                    &format!("must be upstream of dem.outlet_x_m = {outlet}"),
                ));
            }
        }
        if let (Some(inlet), Some(ins)) = (dem.inlet_x_m, &dem.insertion) {
            if !(ins.plane_x_m > inlet) {
                return Err(check.invalid(
                    "dem.inlet_x_m",
                    inlet,
                    &format!(
                        "must be upstream of the insertion plane dem.insertion.plane_x_m = {}",
                        ins.plane_x_m
                    ),
                ));
            }
        }
        if let Some(c) = &dem.coulomb {
            check.range("dem.coulomb.charge_c", c.charge_c)?;
            check.range("dem.coulomb.cutoff_m", c.cutoff_m)?;
            check.count("dem.coulomb.refresh_every_steps", c.refresh_every_steps)?;
            if let Some(l) = c.debye_length_m {
                check.range("dem.coulomb.debye_length_m", l)?;
            }
            check.range("dem.coulomb.relative_permittivity", c.relative_permittivity)?;
            if c.cutoff_m <= 2.0 * radius && !dem.allow_short_coulomb_cutoff {
                return Err(check.invalid(
                    "dem.coulomb.cutoff_m",
                    c.cutoff_m,
                    &format!("is not beyond the contact range (the largest particle diameter, {} m): raise it, or set dem.allow_short_coulomb_cutoff = true", 2.0 * radius),
                ));
            }
        }
        if let Some(ins) = &dem.insertion {
            check.finite("dem.insertion.plane_x_m", ins.plane_x_m)?;
            check.range("dem.insertion.rate_per_s", ins.rate_per_s)?;
            match (ins.velocity_m_s, self.insertion_velocity_m_s()) {
                (Some(v), _) => check.finite3("dem.insertion.velocity_m_s", &v)?,
                (None, Some(_)) => {}
                (None, None) if self.is_dry() => {
                    return Err(check.invalid(
                        "dem.insertion.velocity_m_s",
                        "(absent)",
                        "must be given: the scene has no [fluid] section whose inlet velocity inserted particles could start with",
                    ))
                }
                (None, None) => {
                    return Err(check.invalid(
                        "dem.insertion.velocity_m_s",
                        "(absent)",
                        "must be given: the fluid has no inlet velocity to start inserted particles with (fluid.finite_volume.boundaries.x_min is no velocity inlet, or fluid.flow is not uniform)",
                    ))
                }
            }
            if self.domain.is_none() {
                return Err(check.invalid(
                    "dem.insertion.plane_x_m",
                    ins.plane_x_m,
                    "needs a [domain] to place particles in",
                ));
            }
            if let Some(sizes) = &ins.size_distribution {
                validate_size_distribution(check, sizes)?;
            }
            if let Some(d) = &self.domain {
                let largest = self.diameter_range_m().1;
                for (k, axis) in [(1, 'y'), (2, 'z')] {
                    if d.max_m[k] - d.min_m[k] <= largest {
                        return Err(check.invalid(
                            "dem.insertion.plane_x_m",
                            ins.plane_x_m,
                            &format!("has no room along {axis} for the largest inserted particle ({largest:e} m): the domain is {:e} m wide", d.max_m[k] - d.min_m[k]),
                        ));
                    }
                }
            }
        }
        // An initial particle must not overlap a grain (the wall contact would shoot it out:
        // 0.4 m/s measured from a centre inside one, docs/RELIABILITY.md), nearest image along
        // the periodic axes. Inserted particles avoid the walls by construction.
        let image_periods: [Option<f64>; 2] = core::array::from_fn(|k| {
            self.domain
                .as_ref()
                .filter(|dm| dm.periodic[k])
                .map(|dm| dm.max_m[k] - dm.min_m[k])
        });
        for (i, x) in self.particles.positions_m.iter().enumerate() {
            let r = 0.5 * self.particles.diameter_of(i);
            for (j, c) in dem.cylinders.iter().enumerate() {
                let axis_distance = (0..2)
                    .map(|k| {
                        let mut d = x[k] - c.center_m[k];
                        if let Some(l) = image_periods[k] {
                            d -= l * (d / l).round();
                        }
                        d * d
                    })
                    .sum::<f64>()
                    .sqrt();
                // Touching is allowed, to the rounding of the positions as written.
                if axis_distance < (c.radius_m + r) * (1.0 - 1e-12) {
                    let what = if axis_distance < c.radius_m {
                        "lies inside"
                    } else {
                        "overlaps"
                    };
                    return Err(check.invalid(
                        &format!("particles.positions_m[{i}]"),
                        format!("{x:?}"),
                        &format!(
                            "{what} the grain dem.cylinders[{j}] (centre {axis_distance:e} m from its axis; it touches at {:e} m): move the particle out of the grain",
                            c.radius_m + r
                        ),
                    ));
                }
            }
        }
        // Initial particles must not overlap, also across a periodic side (sorted sweep along
        // the axis the particles spread furthest on, with the nearest image along the
        // periodic axes: O(N log N) plus the pairs within a diameter along it, so the longest
        // axis has the fewest (a 1e5 box 0.8 mm wide and 9.2 mm tall: 2500 neighbours a
        // particle across its width, 220 along its height); along a periodic sweep axis, the
        // particles within a diameter of the two ends are compared across the seam).
        let p = &self.particles.positions_m;
        let periods: [Option<f64>; 3] = core::array::from_fn(|k| {
            self.domain
                .as_ref()
                .filter(|dm| dm.periodic[k])
                .map(|dm| dm.max_m[k] - dm.min_m[k])
        });
        let distance = |a: usize, b: usize| -> f64 {
            (0..3)
                .map(|c| {
                    let mut dx = p[a][c] - p[b][c];
                    if let Some(l) = periods[c] {
                        dx -= l * (dx / l).round();
                    }
                    dx * dx
                })
                .sum::<f64>()
                .sqrt()
        };
        let extent = |k: usize| {
            let (lo, hi) = p
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                    (lo.min(x[k]), hi.max(x[k]))
                });
            hi - lo
        };
        let axis = (0..3)
            .max_by(|&a, &b| extent(a).total_cmp(&extent(b)))
            .expect("three axes");
        let mut order: Vec<usize> = (0..p.len()).collect();
        order.sort_by(|&a, &b| p[a][axis].total_cmp(&p[b][axis]));
        let d = 2.0 * radius;
        let particles = &self.particles;
        let overlap = |a: usize, b: usize| -> Result<(), SceneError> {
            let dist = distance(a, b);
            let touch = 0.5 * (particles.diameter_of(a) + particles.diameter_of(b));
            if dist < touch {
                return Err(check.invalid(
                    &format!("particles.positions_m[{}]", a.max(b)),
                    format!("{:?}", p[a.max(b)]),
                    &format!("overlaps particles.positions_m[{}] (centres {dist:e} m apart, touching at {touch:e} m)", a.min(b)),
                ));
            }
            Ok(())
        };
        for (k, &a) in order.iter().enumerate() {
            for &b in &order[k + 1..] {
                if p[b][axis] - p[a][axis] >= d {
                    break;
                }
                overlap(a, b)?;
            }
        }
        if let (Some(_), Some(dm)) = (periods[axis], &self.domain) {
            let low = order
                .iter()
                .take_while(|&&a| p[a][axis] < dm.min_m[axis] + d);
            for &a in low {
                let high = order
                    .iter()
                    .rev()
                    .take_while(|&&b| p[b][axis] > dm.max_m[axis] - d);
                for &b in high.filter(|&&b| b != a) {
                    overlap(a, b)?;
                }
            }
        }
        Ok(())
    }
}

impl Scene {
    /// `[[dem.materials]]` and `[[dem.pairs]]` in range, resolved into a table of every pair
    /// (`materials.rs`), and every material a particle or wall names known.
    fn validate_materials(&self, check: &Check) -> Result<(), SceneError> {
        let dem = &self.dem;
        for (i, m) in dem.materials.iter().enumerate() {
            let key = |k: &str| format!("dem.materials[{i}].{k}");
            check.range(&key("shear_modulus_pa"), m.shear_modulus_pa)?;
            check.range(&key("poisson_ratio"), m.poisson_ratio)?;
            check.range(&key("density_kg_m3"), m.density_kg_m3)?;
            let optional = [
                ("restitution", m.restitution),
                ("friction", m.friction),
                ("surface_energy_j_m2", m.surface_energy_j_m2),
                ("wall_cohesion_j_m3", m.wall_cohesion_j_m3),
            ];
            for (k, v) in optional {
                if let Some(v) = v {
                    check.range(&key(k), v)?;
                }
            }
        }
        for (i, pair) in dem.pairs.iter().enumerate() {
            let optional = [
                ("restitution", pair.restitution),
                ("friction", pair.friction),
                ("surface_energy_j_m2", pair.surface_energy_j_m2),
                ("wall_cohesion_j_m3", pair.wall_cohesion_j_m3),
            ];
            for (k, v) in optional {
                if let Some(v) = v {
                    check.range(&format!("dem.pairs[{i}].{k}"), v)?;
                }
            }
        }
        let p = &self.particles;
        let walls =
            dem.planes.iter().enumerate().filter_map(|(i, w)| {
                Some((format!("dem.planes[{i}].material"), w.material.as_ref()?))
            });
        let cylinders = dem.cylinders.iter().enumerate().filter_map(|(i, c)| {
            Some((format!("dem.cylinders[{i}].material"), c.material.as_ref()?))
        });
        let named: Vec<(String, &String)> = p
            .materials
            .iter()
            .flatten()
            .enumerate()
            .map(|(i, m)| (format!("particles.materials[{i}]"), m))
            .chain(walls)
            .chain(cylinders)
            .collect();
        let uses = !dem.materials.is_empty() || !dem.pairs.is_empty() || !named.is_empty();
        if dem.material.is_none() && !uses {
            return Ok(());
        }
        let table = crate::MaterialTable::build(dem, p.density_kg_m3)
            .map_err(|(key, value, reason)| check.invalid(&key, value, &reason))?;
        for (key, name) in named {
            if table.index(name).is_none() {
                let known: Vec<&str> = (0..table.len()).map(|i| table.name(i)).collect();
                return Err(check.invalid(
                    &key,
                    format!("{name:?}"),
                    &format!(
                        "is no material (known: {}; add it as a [[dem.materials]] entry)",
                        known.join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }
}

impl Scene {
    /// The `finite-volume` fluid: grid, boundaries (periodic pairs consistent with each other
    /// and with `domain.periodic`), obstacles inside the domain, solver limits.
    fn validate_fluid(&self, check: &Check) -> Result<(), SceneError> {
        let Some(fluid) = &self.fluid else {
            return Ok(());
        };
        let Some(fv) = &fluid.finite_volume else {
            if fluid.solver == FluidSolverKind::FiniteVolume {
                return Err(check.invalid(
                    "fluid.solver",
                    "\"finite-volume\"",
                    "needs a [fluid.finite_volume] section",
                ));
            }
            return Ok(());
        };
        let key = |k: &str| format!("fluid.finite_volume.{k}");
        let Some(domain) = &self.domain else {
            return Err(check.invalid(
                &key("cell_size_m"),
                fv.cell_size_m,
                "needs a [domain] box to put the grid in",
            ));
        };
        check.range(&key("cell_size_m"), fv.cell_size_m)?;
        if let Some(n) = fv.cells.filter(|n| n.contains(&0)) {
            return Err(check.invalid(
                &key("cells"),
                format!("{n:?}"),
                "every axis needs at least 1 cell",
            ));
        }
        let cells = self
            .fluid_cells_f64()
            .expect("a finite-volume section and a domain");
        let total = cells[0] * cells[1] * cells[2];
        if total > 2e8 {
            return Err(check.invalid(
                &key("cell_size_m"),
                fv.cell_size_m,
                &format!("gives {total:e} cells, more than the 2e8 this solver allows"),
            ));
        }
        const AXES: [char; 3] = ['x', 'y', 'z'];
        for (k, axis) in AXES.iter().enumerate() {
            let (lo, hi) = fv.boundaries.axis(k);
            let (lo_key, hi_key) = (
                key(&format!("boundaries.{axis}_min")),
                key(&format!("boundaries.{axis}_max")),
            );
            let (lo_p, hi_p) = (
                *lo == FluidBoundary::Periodic,
                *hi == FluidBoundary::Periodic,
            );
            if lo_p != hi_p {
                let (bad, other) = if lo_p {
                    (&hi_key, &lo_key)
                } else {
                    (&lo_key, &hi_key)
                };
                return Err(check.invalid(
                    bad,
                    "not periodic",
                    &format!(
                        "must be periodic too, because {other} is: periodic sides come in pairs"
                    ),
                ));
            }
            if lo_p != domain.periodic[k] {
                return Err(check.invalid(
                    &format!("domain.periodic[{k}]"),
                    domain.periodic[k],
                    &format!("disagrees with {lo_key} / {hi_key} (periodic: {lo_p}): the fluid and the DEM must see the same periodic pairs"),
                ));
            }
            for (side, b) in [(&lo_key, lo), (&hi_key, hi)] {
                match b {
                    FluidBoundary::VelocityInlet { velocity_m_s } => {
                        check.finite3(&format!("{side}.velocity_m_s"), velocity_m_s)?
                    }
                    FluidBoundary::PressureOutlet { pressure_pa } => {
                        check.finite(&format!("{side}.pressure_pa"), *pressure_pa)?
                    }
                    FluidBoundary::Periodic | FluidBoundary::Wall => {}
                }
            }
        }
        let inside = |k: usize, x: f64| x >= domain.min_m[k] && x <= domain.max_m[k];
        for (i, o) in fv.obstacles.iter().enumerate() {
            let at = key(&format!("obstacles[{i}]"));
            match o {
                FluidObstacle::Cylinder { center_m, radius_m } => {
                    check.range(&format!("{at}.radius_m"), *radius_m)?;
                    if !(center_m.iter().all(|x| x.is_finite())
                        && inside(0, center_m[0])
                        && inside(1, center_m[1]))
                    {
                        return Err(check.invalid(
                            &format!("{at}.center_m"),
                            format!("{center_m:?}"),
                            "lies outside the domain",
                        ));
                    }
                }
                FluidObstacle::Box { min_m, max_m } => {
                    check.finite3(&format!("{at}.min_m"), min_m)?;
                    check.finite3(&format!("{at}.max_m"), max_m)?;
                    if (0..3).any(|k| max_m[k] <= min_m[k]) {
                        return Err(check.invalid(
                            &format!("{at}.max_m"),
                            format!("{max_m:?}"),
                            "must exceed min_m on every axis",
                        ));
                    }
                    if (0..3).any(|k| max_m[k] <= domain.min_m[k] || min_m[k] >= domain.max_m[k]) {
                        return Err(check.invalid(
                            &format!("{at}.min_m"),
                            format!("{min_m:?}"),
                            "the box lies outside the domain",
                        ));
                    }
                }
            }
        }
        check.finite3(
            &key("driving_pressure_gradient_pa_m"),
            &fv.driving_pressure_gradient_pa_m,
        )?;
        check.range(&key("max_cfl"), fv.max_cfl)?;
        check.range(&key("max_viscous_number"), fv.max_viscous_number)?;
        check.range(&key("steady_tolerance"), fv.steady_tolerance)?;
        check.count(&key("steady_max_iterations"), fv.steady_max_iterations)?;
        check.range(
            &key("fluid_fraction_lag_steps"),
            f64::from(fv.fluid_fraction_lag_steps),
        )?;
        Ok(())
    }
}

impl Scene {
    /// `[expect]` (read by the extremes suite only): a message for a failure, a speed bound
    /// for a run, a duration of whole fluid steps.
    fn validate_expect(&self, check: &Check) -> Result<(), SceneError> {
        let Some(e) = &self.expect else {
            return Ok(());
        };
        let fails = e.outcome != Outcome::Runs;
        match (&e.message, fails) {
            (None, true) => {
                return Err(check.invalid(
                    "expect.outcome",
                    format!("{:?}", e.outcome).to_lowercase(),
                    "needs expect.message, a fragment of the error the run must end with",
                ))
            }
            (Some(m), false) => {
                return Err(check.invalid(
                    "expect.message",
                    format!("{m:?}"),
                    "is for a run expected to fail; remove it, or set expect.outcome = \"refused\" or \"stops\"",
                ))
            }
            (Some(m), true) if m.trim().is_empty() => {
                return Err(check.invalid("expect.message", "\"\"", "must not be empty"))
            }
            _ => {}
        }
        match (e.max_speed_m_s, fails) {
            (None, false) => {
                return Err(check.invalid(
                    "expect.outcome",
                    "runs",
                    "needs expect.max_speed_m_s, the fastest a particle may move (it bounds the kinetic energy)",
                ))
            }
            (Some(v), false) => check.range("expect.max_speed_m_s", v)?,
            (Some(v), true) => {
                return Err(check.invalid(
                    "expect.max_speed_m_s",
                    v,
                    "is for a run expected to finish; remove it, or set expect.outcome = \"runs\"",
                ))
            }
            (None, true) => {}
        }
        if let Some(t) = e.end_time_s {
            check.range("expect.end_time_s", t)?;
            let steps = t / self.coupling.dt_fluid_s;
            if (steps - steps.round()).abs() > 1e-6 || steps.round() < 1.0 {
                return Err(check.invalid(
                    "expect.end_time_s",
                    t,
                    &format!(
                        "must be a whole number (>= 1) of fluid steps of {} s",
                        self.coupling.dt_fluid_s
                    ),
                ));
            }
        }
        Ok(())
    }
}

struct Check<'a> {
    path: &'a Path,
}

impl Check<'_> {
    fn invalid(&self, key: &str, value: impl std::fmt::Display, reason: &str) -> SceneError {
        let mut value = value.to_string();
        // A number of many digits (1e308 prints as 309) is shown with its exponent.
        if value.len() > 12 {
            if let Ok(v) = value.parse::<f64>() {
                value = format!("{v:e}");
            }
        }
        SceneError::Invalid {
            at: crate::error::Location::file(self.path),
            key: key.to_owned(),
            value,
            reason: reason.to_owned(),
        }
    }

    /// `value` within the range [`VALUE_RANGES`](crate::ranges::VALUE_RANGES) gives `key`.
    fn range(&self, key: &str, value: f64) -> Result<(), SceneError> {
        let range =
            value_range(key).unwrap_or_else(|| panic!("`{key}` has no range in VALUE_RANGES"));
        if range.contains(value) {
            Ok(())
        } else {
            Err(self.invalid(key, value, &range.refusal(value)))
        }
    }

    /// `value`, named `key`, within the range of `range_key` (an entry of an array of numbers).
    fn range_as(&self, key: &str, range_key: &str, value: f64) -> Result<(), SceneError> {
        let range = value_range(range_key)
            .unwrap_or_else(|| panic!("`{range_key}` has no range in VALUE_RANGES"));
        if range.contains(value) {
            Ok(())
        } else {
            Err(self.invalid(key, value, &range.refusal(value)))
        }
    }

    /// A count (steps, particles, iterations) within the range of `key`.
    fn count(&self, key: &str, value: u64) -> Result<(), SceneError> {
        let range =
            value_range(key).unwrap_or_else(|| panic!("`{key}` has no range in VALUE_RANGES"));
        match range.min {
            Bound::Closed(min) if (value as f64) < min => {
                Err(self.invalid(key, value, &format!("must be at least {min}")))
            }
            _ if range.contains(value as f64) => Ok(()),
            _ => Err(self.invalid(key, value, &range.refusal(value as f64))),
        }
    }

    fn finite(&self, key: &str, value: f64) -> Result<(), SceneError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(self.invalid(key, value, "must be finite"))
        }
    }

    fn finite3(&self, key: &str, v: &[f64; 3]) -> Result<(), SceneError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.invalid(key, format!("{v:?}"), "every component must be finite"))
        }
    }
}

/// `dem.insertion.size_distribution`: every number in its range, the lists of one length, the
/// fractions summing to 1, the log-normal's bounds ordered and holding some of it.
fn validate_size_distribution(check: &Check, sizes: &SizeDistribution) -> Result<(), SceneError> {
    const AT: &str = "dem.insertion.size_distribution";
    match sizes {
        SizeDistribution::Discrete {
            diameters_m,
            number_fractions,
        } => {
            if diameters_m.is_empty() {
                return Err(check.invalid(
                    &format!("{AT}.diameters_m"),
                    "[]",
                    "must list at least one diameter",
                ));
            }
            if number_fractions.len() != diameters_m.len() {
                return Err(check.invalid(
                    &format!("{AT}.number_fractions"),
                    format!("{} entries", number_fractions.len()),
                    &format!(
                        "must have one entry per {AT}.diameters_m ({})",
                        diameters_m.len()
                    ),
                ));
            }
            // Each entry within the range of its list, the entry named.
            for (name, values) in [
                ("diameters_m", diameters_m),
                ("number_fractions", number_fractions),
            ] {
                let key = format!("{AT}.{name}");
                let range = value_range(&key).expect("a range in VALUE_RANGES");
                for (i, v) in values.iter().enumerate() {
                    if !range.contains(*v) {
                        return Err(check.invalid(&format!("{key}[{i}]"), v, &range.refusal(*v)));
                    }
                }
            }
            let sum: f64 = number_fractions.iter().sum();
            if (sum - 1.0).abs() > 1e-9 {
                return Err(check.invalid(
                    &format!("{AT}.number_fractions"),
                    format!("{number_fractions:?}"),
                    &format!("must sum to 1 (they sum to {sum})"),
                ));
            }
        }
        &SizeDistribution::LogNormal {
            median_m,
            geometric_std,
            min_m,
            max_m,
        } => {
            check.range(&format!("{AT}.median_m"), median_m)?;
            check.range(&format!("{AT}.geometric_std"), geometric_std)?;
            check.range(&format!("{AT}.min_m"), min_m)?;
            check.range(&format!("{AT}.max_m"), max_m)?;
            if !(max_m > min_m) {
                return Err(check.invalid(
                    &format!("{AT}.max_m"),
                    max_m,
                    &format!("must exceed {AT}.min_m = {min_m}"),
                ));
            }
            let share = sizes.truncated_share();
            if !(share >= 0.01) {
                return Err(check.invalid(
                    &format!("{AT}.max_m"),
                    max_m,
                    &format!("and {AT}.min_m = {min_m} hold {:.2e} of the log-normal (median {median_m}, geometric_std {geometric_std}): at least 1 % is needed; widen the bounds or move them towards the median", share),
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::testing::{parse, MATERIAL, MINIMAL};
    use crate::CoulombImages;

    /// Values that once passed validation and then panicked (a wait too long for a Duration)
    /// or ran "forever" (2^64 - 1 steps), or finished with infinite energies.
    #[test]
    fn values_beyond_what_a_run_can_hold_are_refused_naming_the_key() {
        for (from, to, key) in [
            (
                "substeps = 100",
                "substeps = 100\ntimeout_s = 1e20",
                "coupling.timeout_s",
            ),
            (
                "substeps = 100",
                "substeps = 100\nconnect_timeout_s = 1e308",
                "coupling.connect_timeout_s",
            ),
            ("end_time_s = 1e-4", "end_time_s = 1e308", "run.end_time_s"),
            (
                "end_time_s = 1e-4",
                "end_time_s = 1e-4\ngravity_m_s2 = [0.0, 0.0, -1e308]",
                "run.gravity_m_s2",
            ),
            (
                "density_kg_m3 = 998.2",
                "density_kg_m3 = 1e308",
                "fluid.density_kg_m3",
            ),
        ] {
            let text = MINIMAL.replacen(from, to, 1);
            assert_ne!(text, MINIMAL);
            let e = parse(&text).unwrap_err().to_string();
            assert!(e.contains(key) && e.contains("at most"), "{key}: {e}");
            // Issue 19 item 11: a huge value is shown with its exponent, not as 300 digits.
            assert!(!e.contains("0000000000"), "{key}: {e}");
        }
    }

    /// An initial particle in a grain, or overlapping one (also through the periodic side,
    /// the grain's image at y + 1 mm), is refused naming the particle and the grain; one just
    /// touching it loads (docs/RELIABILITY.md).
    #[test]
    fn an_initial_particle_in_a_grain_is_refused_naming_both() {
        let scene = |y_m: f64| {
            MINIMAL.replacen(
                "positions_m = [[0.0, 0.0, 0.0]]",
                &format!(
                    "positions_m = [[0.1e-3, 0.5e-3, 0.0], [0.5e-3, {y_m:e}, 0.0]]
                     [domain]
min_m = [0.0, 0.0, -0.05e-3]
max_m = [1e-3, 1e-3, 0.05e-3]
                     periodic = [false, true, true]
                     [dem]
cylinders = [{{ center_m = [0.5e-3, 0.0], radius_m = 0.2e-3 }}]"
                ),
                1,
            )
        };
        // Centre inside the grain; 5 um into it from the image side (touching at 0.21 mm).
        for (y, what) in [(0.1e-3, "lies inside"), (0.795e-3, "overlaps")] {
            let e = parse(&scene(y)).unwrap_err().to_string();
            assert!(
                e.contains("particles.positions_m[1]")
                    && e.contains(what)
                    && e.contains("dem.cylinders[0]"),
                "{y}: {e}"
            );
        }
        parse(&scene(0.79e-3)).unwrap();
        parse(&scene(0.21e-3)).unwrap();
    }

    /// `run.name` names the default output folder and the run id: it may not escape
    /// `results/`, be absolute, or start the run id with "-".
    #[test]
    fn a_run_name_that_is_not_a_plain_folder_name_is_refused() {
        for bad in ["../../x", "/tmp/x", "", "-x", ".hidden", "caf\u{e9}", "a b"] {
            let text = MINIMAL.replacen("name = \"t\"", &format!("name = {bad:?}"), 1);
            let e = parse(&text).unwrap_err().to_string();
            assert!(e.contains("run.name"), "{bad:?}: {e}");
        }
        for good in ["case1", "two-way_short.v2"] {
            let text = MINIMAL.replacen("name = \"t\"", &format!("name = {good:?}"), 1);
            parse(&text).unwrap();
        }
    }

    #[test]
    fn out_of_range_values_name_key_and_value() {
        let cases = [
            (
                "diameter_m = 20e-6",
                "diameter_m = -1.0",
                "particles.diameter_m` = -1",
            ),
            (
                "dt_dem_s = 1e-7",
                "dt_dem_s = 2e-7",
                "coupling.dt_fluid_s` = 0.00001",
            ),
            ("end_time_s = 1e-4", "end_time_s = 1.5e-5", "run.end_time_s"),
            ("capacity = 4", "capacity = 0", "particles.capacity` = 0"),
        ];
        for (from, to, expected) in cases {
            let msg = parse(&MINIMAL.replace(from, to)).unwrap_err().to_string();
            assert!(msg.contains(expected), "{to}: {msg}");
        }
    }

    #[test]
    fn bad_dem_scenes_are_refused_naming_the_key() {
        let with = |extra: &str| parse(&format!("{MINIMAL}{extra}"));
        assert!(with(MATERIAL).is_ok());
        let cases = [
            (
                MATERIAL.replace("0.55", "0.0"),
                "dem.material.restitution` = 0: must lie in (0, 1]",
            ),
            (
                MATERIAL.replace("0.55", "1.2"),
                "dem.material.restitution` = 1.2",
            ),
            (
                MATERIAL.replace("1e7", "-5"),
                "dem.material.shear_modulus_pa` = -5",
            ),
            (
                MATERIAL.replace("1e7", "0"),
                "dem.material.shear_modulus_pa` = 0",
            ),
            (
                format!("{MATERIAL}[dem.coulomb]\ncharge_c = 1e-14\ncutoff_m = 1e-5\n"),
                "dem.coulomb.cutoff_m` = 0.00001: is not beyond the contact range",
            ),
            (
                format!("{MATERIAL}normal_model = \"jkr\"\n"),
                "dem.material.surface_energy_j_m2` = 0: must be > 0 with dem.material.normal_model = \"jkr\"",
            ),
            (
                format!("{MATERIAL}normal_model = \"hertz\"\nsurface_energy_j_m2 = 0.1\n"),
                "dem.material.surface_energy_j_m2` = 0.1: is ignored by dem.material.normal_model = \"hertz\"",
            ),
            (
                format!("{MATERIAL}wall_cohesion_model = \"linear\"\n"),
                "dem.material.wall_cohesion_j_m3` = 0: must be > 0 with dem.material.wall_cohesion_model = \"linear\"",
            ),
            (
                format!("{MATERIAL}wall_cohesion_model = \"none\"\nwall_cohesion_j_m3 = 1e3\n"),
                "dem.material.wall_cohesion_j_m3` = 1000: is ignored by dem.material.wall_cohesion_model = \"none\"",
            ),
            (
                format!("{MATERIAL}normal_model = \"dmt\"\n"),
                "`dem.material.normal_model`: unknown variant `dmt`, expected `hertz` or `jkr`",
            ),
            (
                format!("{MATERIAL}wall_cohesion_model = \"sjkr\"\n"),
                "`dem.material.wall_cohesion_model`: unknown variant `sjkr`, expected `none` or `linear`",
            ),
        ];
        for (extra, expected) in cases {
            let msg = with(&extra).unwrap_err().to_string();
            assert!(msg.contains(expected), "{extra}: {msg}");
        }
        // An open inlet must lie upstream of the outlet and of the insertion plane.
        let open = |inlet: &str, plane: &str| {
            format!("\n[domain]\nmin_m = [-1e-3, -1e-3, -1e-3]\nmax_m = [1e-3, 1e-3, 1e-3]\n[dem]\noutlet_x_m = 1e-3\ninlet_x_m = {inlet}\n[dem.insertion]\nplane_x_m = {plane}\nrate_per_s = 10\nvelocity_m_s = [0.0, 0.0, 0.0]\n")
        };
        assert!(
            with(&open("0.0", "0.3e-3")).is_ok(),
            "{:?}",
            with(&open("0.0", "0.3e-3"))
        );
        let msg = with(&open("2e-3", "0.3e-3")).unwrap_err().to_string();
        assert!(
            msg.contains("dem.inlet_x_m` = 0.002: must be upstream of dem.outlet_x_m"),
            "{msg}"
        );
        let msg = with(&open("0.5e-3", "0.3e-3")).unwrap_err().to_string();
        assert!(
            msg.contains("must be upstream of the insertion plane"),
            "{msg}"
        );
        // Coulomb's options: the images by name, the permittivity positive and finite.
        let coulomb = |options: &str| {
            with(&format!(
                "{MATERIAL}[dem.coulomb]\ncharge_c = 1e-14\ncutoff_m = 2e-4\n{options}"
            ))
        };
        let c = coulomb("").unwrap().dem.coulomb.unwrap();
        assert_eq!(
            (c.images, c.relative_permittivity),
            (CoulombImages::Sum, 1.0)
        );
        for (text, images) in [
            ("sum", CoulombImages::Sum),
            ("nearest", CoulombImages::Nearest),
            ("none", CoulombImages::FreeSpace),
        ] {
            let c = coulomb(&format!(
                "images = \"{text}\"\nrelative_permittivity = 78.5\n"
            ));
            let c = c.unwrap().dem.coulomb.unwrap();
            assert_eq!((c.images, c.relative_permittivity), (images, 78.5));
        }
        let msg = coulomb("images = \"all\"\n").unwrap_err().to_string();
        assert!(
            msg.contains(
                "`dem.coulomb.images`: unknown variant `all`, expected one of `sum`, `nearest`, `none`"
            ),
            "{msg}"
        );
        for bad in ["0.0", "-78.5", "nan", "inf"] {
            let msg = coulomb(&format!("relative_permittivity = {bad}\n"))
                .unwrap_err()
                .to_string();
            assert!(
                msg.contains("dem.coulomb.relative_permittivity")
                    && msg.contains("must be a finite number > 0"),
                "{bad}: {msg}"
            );
        }
        // The explicit override lets a short cutoff through.
        let short_ok = format!("\n[dem]\nallow_short_coulomb_cutoff = true\n{MATERIAL}[dem.coulomb]\ncharge_c = 1e-14\ncutoff_m = 1e-5\n");
        assert!(with(&short_ok).is_ok(), "{:?}", with(&short_ok));
        for (key, text) in [
            (
                "particles.density_kg_m3",
                MINIMAL.replace("density_kg_m3 = 2600", "density_kg_m3 = -1"),
            ),
            (
                "particles.diameter_m",
                MINIMAL.replace("diameter_m = 20e-6", "diameter_m = 0"),
            ),
        ] {
            let msg = parse(&text).unwrap_err().to_string();
            assert!(msg.contains(key), "{msg}");
        }
    }

    /// `particles.velocities_m_s` and `angular_velocities_rad_s`: one finite entry per
    /// position; a refusal names the key (with the entry's index) and the line that wrote it.
    #[test]
    fn per_particle_initial_state_is_checked_naming_the_key_and_line() {
        let two = MINIMAL.replace(
            "positions_m = [[0.0, 0.0, 0.0]]",
            "positions_m = [[0.0, 0.0, 0.0], [5e-5, 0.0, 0.0]]",
        );
        let line = two.lines().count() + 1;
        let with = |extra: &str| parse(&format!("{two}{extra}\n"));
        let s = with("velocities_m_s = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]\nangular_velocities_rad_s = [[0.0, 0.0, 0.0], [0.0, 2.0, 0.0]]").unwrap();
        let p = &s.particles;
        assert_eq!(p.initial_velocity_of(1), [-1.0, 0.0, 0.0]);
        assert_eq!(p.initial_angular_velocity_of(1), [0.0, 2.0, 0.0]);
        let s = with("initial_velocity_m_s = [0.5, 0.0, 0.0]").unwrap();
        let p = &s.particles;
        assert_eq!(p.initial_velocity_of(1), [0.5, 0.0, 0.0]);
        assert_eq!(p.initial_angular_velocity_of(1), [0.0; 3]);
        for key in ["velocities_m_s", "angular_velocities_rad_s"] {
            let cases = [
                (
                    format!("{key} = [[1.0, 0.0, 0.0]]"),
                    format!("case.toml:{line}:1: `particles.{key}` = 1 entry: must have one entry per particles.positions_m (2)"),
                ),
                (
                    format!("{key} = [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]"),
                    format!("`particles.{key}` = 3 entries: must have one entry per particles.positions_m (2)"),
                ),
                (
                    format!("{key} = [[1.0, 0.0, 0.0], [1.0, nan, 0.0]]"),
                    format!("case.toml:{line}:"),
                ),
                (
                    format!("{key} = [[1.0, 0.0, 0.0], [1.0, inf, 0.0]]"),
                    format!("`particles.{key}[1]` = [1.0, inf, 0.0]: every component must be finite"),
                ),
                (
                    format!("{key} = [[1.0, 0.0, 0.0], [1.0, 0.0]]"),
                    format!("case.toml:{line}:"),
                ),
            ];
            for (extra, expected) in cases {
                let msg = with(&extra).unwrap_err().to_string();
                assert!(msg.contains(&expected), "{extra}: {msg}");
                assert!(msg.contains(&format!("particles.{key}")), "{extra}: {msg}");
            }
        }
        let msg = with("initial_velocity_m_s = [0.5, 0.0, 0.0]\nvelocities_m_s = [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]")
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("`particles.initial_velocity_m_s` = [0.5, 0.0, 0.0]: is ignored when particles.velocities_m_s"),
            "{msg}"
        );
    }

    /// `dem.max_overlap_fraction`: 0.1 when absent, taken as given within (0, 1], refused
    /// outside naming the key and its line.
    #[test]
    fn the_overlap_limit_is_a_key_with_a_range() {
        assert_eq!(parse(MINIMAL).unwrap().dem.max_overlap_fraction, 0.1);
        let line = MINIMAL.lines().count() + 2;
        let with = |v: &str| parse(&format!("{MINIMAL}[dem]\nmax_overlap_fraction = {v}\n"));
        assert_eq!(with("0.25").unwrap().dem.max_overlap_fraction, 0.25);
        assert_eq!(with("1.0").unwrap().dem.max_overlap_fraction, 1.0);
        for (bad, reason) in [
            ("0.0", "must lie in (0, 1]"),
            ("-0.1", "must lie in (0, 1]"),
            ("nan", "must lie in (0, 1]"),
            ("inf", "must be at most 1e0"),
            ("1.5", "must be at most 1e0 (an overlap of a whole radius"),
        ] {
            let msg = with(bad).unwrap_err().to_string();
            assert!(
                msg.starts_with(&format!(
                    "case.toml:{line}:1: `dem.max_overlap_fraction` = "
                )) && msg.contains(reason),
                "{bad}: {msg}"
            );
        }
    }

    #[test]
    fn overlapping_initial_particles_are_refused() {
        let with = |positions: &str| {
            MINIMAL.replace(
                "positions_m = [[0.0, 0.0, 0.0]]",
                &format!("positions_m = {positions}"),
            )
        };
        // The first three apart along x; then spread along z, the sweep's axis, with a pair
        // apart along x alone: both found.
        for (positions, pair) in [
            (
                "[[0.0, 0.0, 0.0], [5e-5, 0, 0], [1.5e-5, 0.0, 0.0]]",
                (2, 0),
            ),
            (
                "[[0.0, 0.0, 0.0], [0.0, 0.0, 1e-3], [1.5e-5, 0.0, 1e-3]]",
                (2, 1),
            ),
        ] {
            let msg = parse(&with(positions)).unwrap_err().to_string();
            assert!(
                msg.contains(&format!("particles.positions_m[{}]", pair.0))
                    && msg.contains(&format!("overlaps particles.positions_m[{}]", pair.1)),
                "{msg}"
            );
        }
        let apart = with("[[0.0, 0.0, 0.0], [2e-5, 0.0, 0.0]]");
        assert!(parse(&apart).is_ok(), "touching is not overlapping");
        // Across a periodic side: 1 um and 999 um in a 1 mm periodic box are 2 um apart.
        for axis in 0..3 {
            let mut a = [5e-4; 3];
            let mut b = [5e-4; 3];
            a[axis] = 1e-6;
            b[axis] = 999e-6;
            let text = MINIMAL.replace(
                "positions_m = [[0.0, 0.0, 0.0]]",
                &format!(
                    "positions_m = [{a:?}, {b:?}]\n[domain]\nmin_m = [0.0, 0.0, 0.0]\nmax_m = [1e-3, 1e-3, 1e-3]\nperiodic = [true, true, true]"
                ),
            );
            let msg = parse(&text).unwrap_err().to_string();
            assert!(
                msg.contains("overlaps particles.positions_m[0]"),
                "axis {axis}: {msg}"
            );
        }
    }

    /// `[expect]` is read by the extremes suite only, but a declaration it cannot check is
    /// refused naming the key: a failure without its message, a run without its speed bound,
    /// a message for a run, a duration of part of a fluid step.
    #[test]
    fn an_expectation_the_extremes_suite_cannot_check_is_refused_naming_the_key() {
        let with = |table: &str| parse(&format!("{MINIMAL}\n[expect]\n{table}\n"));
        for ok in [
            "outcome = \"runs\"\nmax_speed_m_s = 0.1",
            "outcome = \"stops\"\nmessage = \"Rayleigh\"",
            "outcome = \"refused\"\nmessage = \"x\"\nend_time_s = 2e-5",
        ] {
            assert!(with(ok).is_ok(), "{ok}: {:?}", with(ok));
        }
        assert!(with("outcome = \"runs\"\nmax_speed_m_s = 0.1")
            .unwrap()
            .expect
            .is_some());
        for (bad, key, line) in [
            ("outcome = \"stops\"", "expect.outcome", 22),
            ("outcome = \"runs\"", "expect.outcome", 22),
            (
                "outcome = \"runs\"\nmax_speed_m_s = 1\nmessage = \"x\"",
                "expect.message",
                24,
            ),
            (
                "outcome = \"refused\"\nmessage = \"x\"\nmax_speed_m_s = 1",
                "expect.max_speed_m_s",
                24,
            ),
            (
                "outcome = \"runs\"\nmax_speed_m_s = -1",
                "expect.max_speed_m_s",
                23,
            ),
            (
                "outcome = \"runs\"\nmax_speed_m_s = 1\nend_time_s = 1.5e-5",
                "expect.end_time_s",
                24,
            ),
            ("outcome = \"stops\"\nmessage = \" \"", "expect.message", 23),
        ] {
            let msg = with(bad).unwrap_err().to_string();
            assert!(
                msg.starts_with(&format!("case.toml:{line}:1: `{key}`")),
                "{bad}: {msg}"
            );
        }
        let msg = with("outcome = \"maybe\"").unwrap_err().to_string();
        assert!(msg.contains("outcome") && msg.contains("maybe"), "{msg}");
    }
}
