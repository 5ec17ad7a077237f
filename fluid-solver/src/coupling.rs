//! Particle-to-grid mapping for two-way coupling: each particle's volume becomes solid volume in
//! the cells (the fluid fraction eps), and the momentum it took from the fluid becomes a
//! momentum source on the velocity faces, with the opposite sign.
//!
//! Both use one separable tent kernel of half-width L (`coupling.mapping_half_width_m`):
//! w(x) = prod_a max(0, 1 - |x_a - x_node,a| / L), evaluated on each field's own lattice (cell
//! centres for the volume, the staggered faces for each momentum component). L = h is
//! cloud-in-cell; the default L = 2 d, with d each particle's own diameter, spreads a 20 um
//! particle over about 4 x 4 x 4 cells of 20 um, so that a particle crossing a cell changes
//! eps by a few per cent, not by half (cells here hold only 1.9 particle volumes); mixed sizes
//! each spread over their own kernel, so a large particle's peak solid fraction is a small
//! one's, not a thousand times it.
//!
//! Conservation is exact by construction: the weights of a particle are multiplied by what each
//! node can hold (the open volume of a cell, the open area of an active face; 0 for solid
//! cells, walls, inlets and anything outside the domain) and renormalised to sum to one. A
//! particle next to a cylinder or the inlet therefore puts all of its volume and momentum into
//! the fluid nodes around it. The mapped totals are recomputed from the fields (not from the
//! particles) for the momentum balance of [`MappingReport`].
//!
//! Periodic axes wrap (a kernel wider than the period visits a node more than once, which is
//! still a partition of one).

use crate::flow::FlowState;
use crate::grid::{FluidGrid, Layout, NodeKind, NONE};
use cfddem_scene::PeriodicWeight;
use coupling_protocol::ParticleState;
use nalgebra::{Point3, Vector3};

/// What a mapping did, for the time series and the momentum balance.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MappingReport {
    /// Volume of the particles, m^3 (4/3 pi r^3 summed).
    pub particle_volume_m3: f64,
    /// Solid volume the cells hold after the mapping, m^3: equals the particle volume to
    /// round-off.
    pub mapped_volume_m3: f64,
    /// Cells whose fluid fraction fell below `coupling.min_fluid_fraction` and was clamped.
    pub clamped_cells: usize,
    /// Momentum the particles report from the fluid over the last interval, N s.
    pub momentum_to_particles_n_s: [f64; 3],
    /// Momentum the sources take out of the fluid over one step, N s (sum of source x face
    /// volume x dt, plus the pressure-gradient force's reaction when that force is on).
    pub momentum_from_fluid_n_s: [f64; 3],
    /// Largest |eps_mapped - eps_in_use| over the cells after this mapping.
    pub fluid_fraction_drift: f64,
    /// Whether the fluid fraction in use was replaced (the pressure matrix is refactorised).
    pub fluid_fraction_updated: bool,
    /// Momentum the mean pressure gradient of `coupling.periodic_weight` gives the fluid over
    /// one step along each balanced axis, N s (summed from the field it added).
    pub periodic_balance_n_s: [f64; 3],
    /// What the particles and that gradient together give the fluid along each balanced axis
    /// over one step, N s, summed from the final source field: zero to round-off.
    pub periodic_net_n_s: [f64; 3],
    /// The sum of |source| over the faces before the balance, times face volume and dt, N s:
    /// the scale of the round-off in `periodic_net_n_s` (the particles' momenta may cancel in
    /// a column, leaving a balance far smaller than the terms the net is summed from).
    pub periodic_scale_n_s: [f64; 3],
}

impl MappingReport {
    /// |given - taken| / max(|given|, |taken|), over the components; 0 when nothing moved.
    pub fn momentum_imbalance(&self) -> f64 {
        let a = Vector3::from(self.momentum_to_particles_n_s);
        let b = Vector3::from(self.momentum_from_fluid_n_s);
        // The largest |component|, with f64::max from 0 (nalgebra's `amax` would not skip a NaN).
        let largest = |v: Vector3<f64>| v.abs().fold(0.0, f64::max);
        let diff = largest(a - b);
        let scale = largest(a).max(largest(b));
        if scale > 0.0 {
            diff / scale
        } else {
            0.0
        }
    }

    /// |net| / max(|balance|, scale) over the balanced axes: how far the mean pressure
    /// gradient is from cancelling what the particles took along them, relative to the sum of
    /// the magnitudes the net is summed from (round-off; 0 when nothing moved). Relative to the
    /// balance alone, particles whose momenta cancel in a column (a pack symmetric about the
    /// slab's mid-plane) left a balance of round-off size and a ratio of round-off to
    /// round-off: 9e-5 for `cases/extremes/packed-throat.toml`, which stopped the run.
    pub fn periodic_imbalance(&self) -> f64 {
        (0..3)
            .map(|k| {
                let scale = self.periodic_balance_n_s[k]
                    .abs()
                    .max(self.periodic_scale_n_s[k]);
                if scale > 0.0 {
                    (self.periodic_net_n_s[k] / scale).abs()
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max)
    }

    /// (mapped - particle volume) / particle volume; 0 without particles.
    pub fn volume_error(&self) -> f64 {
        if self.particle_volume_m3 > 0.0 {
            (self.mapped_volume_m3 - self.particle_volume_m3) / self.particle_volume_m3
        } else {
            self.mapped_volume_m3
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MappingError {
    #[error("particle {id} at ({:e}, {:e}, {:e}) m has no fluid {what} within four times the mapping kernel (coupling.mapping_half_width_m = {half_width_m:e} m): is it inside a solid? Widen the kernel or check the DEM walls", position[0], position[1], position[2])]
    NoFluidNode {
        id: u64,
        position: [f64; 3],
        what: &'static str,
        half_width_m: f64,
    },
}

/// Settings of the mapping (from `[coupling]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MappingParams {
    /// The kernel's half-width L, m: of every particle, or, with `half_width_diameters`, of
    /// those reported without a radius (just departed: momentum, no volume).
    pub half_width_m: f64,
    /// `Some(k)`: each particle's kernel is k times its own diameter (`coupling`'s default
    /// k = 2, `Scene::mapping_half_width_diameters`), so that a particle ten times larger
    /// spreads over a kernel ten times wider and holds the same peak solid fraction; at least
    /// the smaller of `half_width_m` and a cell (a kernel narrower than a cell finds no node).
    pub half_width_diameters: Option<f64>,
    pub min_fluid_fraction: f64,
    /// Replace the fluid fraction in use only when it moved by more than this.
    pub fluid_fraction_tolerance: f64,
    /// How far ahead of the particles the fluid fraction is mapped, s: each particle's volume
    /// goes where its velocity takes it in this time, so that a fluid fraction used this much
    /// later (`fluid.finite_volume.fluid_fraction_lag_steps` coupling steps) is where the
    /// particles are then. 0: where they are. The momentum is always mapped where they are.
    pub volume_lead_s: f64,
    /// Axes along which a pressure gradient gives the fluid back, every step, what the
    /// particles took from it (`Scene::periodic_weight_axes`).
    pub periodic_weight_axes: [bool; 3],
    /// Over what that gradient is uniform: each column along the axis, or the whole domain.
    pub periodic_weight: PeriodicWeight,
}

/// One lattice the kernel spreads onto: node positions, and what each node can hold.
struct Lattice {
    layout: Layout,
    /// Node position along axis a of real index i: origin_a + (i + shift_a) h_a.
    shift: [f64; 3],
    /// Capacity per padded node (open volume or open-area fraction); 0 = takes nothing.
    capacity: Vec<f64>,
}

/// Maps particles onto a grid; keeps its scratch between calls.
pub struct ParticleMapper {
    params: MappingParams,
    cells: Lattice,
    faces: [Lattice; 3],
    /// Per balanced axis, the groups over which the balancing gradient is uniform (a column
    /// along the axis, or the whole domain).
    balance_groups: [BalanceGroups; 3],
    /// Solid volume per padded cell, m^3, as mapped this step.
    solid: Vec<f64>,
    /// The cells holding solid volume this step (each once).
    touched: Vec<usize>,
    /// The cells whose fluid fraction in use is not 1, as of `FlowState::coupling_revision`
    /// `in_use_revision` (rescanned when someone else changed it).
    in_use: Vec<usize>,
    in_use_revision: Option<u64>,
    scratch: KernelScratch,
}

/// Groups of faces of one velocity component that each share one balancing pressure gradient,
/// each face with its share of it (open-area fraction over the group's sum: the shares add up
/// to one). The groups' faces are stored one group after the other in one vector.
#[derive(Default)]
struct BalanceGroups {
    faces: Vec<(usize, f64)>,
    /// Where each group starts in `faces`, and the end of the last.
    starts: Vec<usize>,
}

impl BalanceGroups {
    fn is_empty(&self) -> bool {
        self.faces.is_empty()
    }

    /// The groups in order, each its faces with their shares.
    fn iter(&self) -> impl Iterator<Item = &[(usize, f64)]> {
        self.starts.windows(2).map(|w| &self.faces[w[0]..w[1]])
    }

    /// The groups of component `c`: one per column along axis c (the faces with the same
    /// transverse indices), or one for the whole lattice.
    fn of(lattice: &Lattice, c: usize, weight: PeriodicWeight) -> BalanceGroups {
        let mut groups: std::collections::BTreeMap<[isize; 2], Vec<(usize, f64)>> =
            Default::default();
        let (a, b) = ((c + 1) % 3, (c + 2) % 3);
        lattice.layout.for_each_real(|r| {
            let p = lattice.layout.index(r);
            if lattice.capacity[p] > 0.0 {
                let key = match weight {
                    PeriodicWeight::Column => [r[a], r[b]],
                    _ => [0, 0],
                };
                groups
                    .entry(key)
                    .or_default()
                    .push((p, lattice.capacity[p]));
            }
        });
        let mut out = BalanceGroups {
            faces: Vec::new(),
            starts: vec![0],
        };
        for mut faces in groups.into_values() {
            let total: f64 = faces.iter().map(|f| f.1).sum();
            faces.iter_mut().for_each(|f| f.1 /= total);
            out.faces.extend(faces);
            out.starts.push(out.faces.len());
        }
        out
    }
}

/// `values.iter().sum()`, with the same bits, faster for a mostly zero field: exact zeros are
/// skipped, which changes nothing (a zero added to a nonzero sum leaves it as it is, and a
/// nonzero term added to a zero of either sign gives the term), except the sign of an
/// all-zero result, summed in full then. Runs of zeros are skipped a block at a time (a test
/// of the block's bits that the compiler vectorises).
fn sum_in_order(values: &[f64]) -> f64 {
    nonzero_sum_in_order(values, |v| v).unwrap_or_else(|| values.iter().sum())
}

/// `values.iter().map(|v| v.abs()).sum()` with the same bits, as [`sum_in_order`].
fn abs_sum_in_order(values: &[f64]) -> f64 {
    nonzero_sum_in_order(values, f64::abs).unwrap_or_else(|| values.iter().map(|v| v.abs()).sum())
}

/// The in-order sum of `term(v)` over the nonzero `values`, or `None` when it is zero (whose
/// sign the skipped zeros decide).
#[inline(always)]
fn nonzero_sum_in_order(values: &[f64], term: impl Fn(f64) -> f64) -> Option<f64> {
    const BLOCK: usize = 16;
    let mut s = std::iter::empty::<f64>().sum::<f64>();
    let mut add = |block: &[f64]| {
        for &v in block {
            if v != 0.0 {
                s += term(v);
            }
        }
    };
    let blocks = values.chunks_exact(BLOCK);
    let rest = blocks.remainder();
    for block in blocks {
        // Any bit but the sign's set: some v != 0.0 (or a NaN).
        if block.iter().fold(0u64, |a, v| a | (v.to_bits() << 1)) != 0 {
            add(block);
        }
    }
    add(rest);
    (s != 0.0).then_some(s)
}

/// Kernel nodes of the current particle: per axis, and their products (padded index, weight).
#[derive(Default)]
struct KernelScratch {
    axis_nodes: [Vec<(isize, f64)>; 3],
    nodes: Vec<(usize, f64)>,
}

/// The kernel of particle `p` on `lattice`, or the error naming it.
fn spread<'a>(
    grid: &FluidGrid,
    lattice: &Lattice,
    half_width: f64,
    p: &ParticleState,
    what: &'static str,
    scratch: &'a mut KernelScratch,
) -> Result<&'a [(usize, f64)], MappingError> {
    let KernelScratch { axis_nodes, nodes } = scratch;
    let x = Point3::from(p.position_m);
    kernel(grid, lattice, half_width, &x, axis_nodes, nodes).ok_or(MappingError::NoFluidNode {
        id: p.id,
        position: p.position_m,
        what,
        half_width_m: half_width,
    })?;
    Ok(nodes)
}

impl ParticleMapper {
    pub fn new(grid: &FluidGrid, params: MappingParams) -> ParticleMapper {
        let cl = &grid.cells.layout;
        let mut cell_capacity = vec![0.0; cl.len];
        cl.for_each_real(|r| {
            let p = cl.index(r);
            if grid.cells.unknown[p] != NONE {
                cell_capacity[p] = grid.cells.open_volume[p];
            }
        });
        let faces = core::array::from_fn(|c| {
            let f = &grid.faces[c];
            let full: f64 = (0..3).filter(|&a| a != c).map(|a| grid.h[a]).product();
            let capacity = f
                .kind
                .iter()
                .zip(&f.open_area)
                .map(|(k, a)| {
                    if *k == NodeKind::Active {
                        a / full
                    } else {
                        0.0
                    }
                })
                .collect();
            Lattice {
                layout: f.layout.clone(),
                shift: core::array::from_fn(|a| if a == c { 0.0 } else { 0.5 }),
                capacity,
            }
        });
        let balance_groups = core::array::from_fn(|c| {
            if params.periodic_weight_axes[c] {
                BalanceGroups::of(&faces[c], c, params.periodic_weight)
            } else {
                BalanceGroups::default()
            }
        });
        ParticleMapper {
            params,
            balance_groups,
            cells: Lattice {
                layout: cl.clone(),
                shift: [0.5; 3],
                capacity: cell_capacity,
            },
            faces,
            solid: vec![0.0; cl.len],
            touched: Vec::new(),
            in_use: Vec::new(),
            in_use_revision: None,
            scratch: KernelScratch::default(),
        }
    }

    pub fn params(&self) -> &MappingParams {
        &self.params
    }

    /// Maps `particles` into `state`: the fluid fraction (replaced in `state.eps` when it moved
    /// by more than the tolerance) and the momentum source of the next step of `dt_s`, which
    /// removes from the fluid what the particles report in `momentum_from_fluid_n_s`, less
    /// `reaction_n_s[i]` (momentum whose reaction the fluid already carries, e.g. through its
    /// -eps grad p term; empty = none).
    pub fn map(
        &mut self,
        grid: &FluidGrid,
        particles: &[ParticleState],
        reaction_n_s: &[Vector3<f64>],
        dt_s: f64,
        state: &mut FlowState,
    ) -> Result<MappingReport, MappingError> {
        let mut report = MappingReport::default();
        let cell_volume = grid.h[0] * grid.h[1] * grid.h[2];
        for &c in &self.touched {
            self.solid[c] = 0.0;
        }
        self.touched.clear();
        for c in 0..3 {
            state.source[c].fill(0.0);
        }
        let (fixed, per_diameter) = (self.params.half_width_m, self.params.half_width_diameters);
        let floor = fixed.min(grid.h.iter().copied().fold(0.0, f64::max));
        // The report's two momentum sums, N s.
        let mut to_particles = Vector3::zeros();
        let mut from_fluid = Vector3::zeros();
        for (i, p) in particles.iter().enumerate() {
            let volume = 4.0 / 3.0 * core::f64::consts::PI * p.radius_m.powi(3);
            report.particle_volume_m3 += volume;
            let mut j = Vector3::from(p.momentum_from_fluid_n_s);
            to_particles += j;
            if let Some(r) = reaction_n_s.get(i) {
                j -= r;
                from_fluid += r;
            }
            // This particle's kernel: its own size, unless the scene fixes one for all; never
            // narrower than a cell (cloud-in-cell) or the fixed kernel, whichever is less.
            let l = match per_diameter {
                Some(k) if p.radius_m > 0.0 => (k * (2.0 * p.radius_m)).max(floor),
                _ => fixed,
            };
            if volume > 0.0 {
                let lead = self.params.volume_lead_s;
                let ahead = ParticleState {
                    position_m: core::array::from_fn(|k| {
                        p.position_m[k] + p.velocity_m_s[k] * lead
                    }),
                    ..*p
                };
                let at = if lead > 0.0 { &ahead } else { p };
                // A position ahead whose kernel finds no fluid (it would be inside a solid)
                // falls back to where the particle is, which must find some.
                if let Err(e) = spread(grid, &self.cells, l, at, "cell", &mut self.scratch) {
                    if lead == 0.0 {
                        return Err(e);
                    }
                    spread(grid, &self.cells, l, p, "cell", &mut self.scratch)?;
                }
                for &(node, w) in &self.scratch.nodes {
                    if self.solid[node] == 0.0 {
                        self.touched.push(node);
                    }
                    self.solid[node] += volume * w;
                }
            }
            for c in 0..3 {
                if j[c] == 0.0 {
                    continue;
                }
                let nodes = spread(
                    grid,
                    &self.faces[c],
                    l,
                    p,
                    "velocity face",
                    &mut self.scratch,
                )?;
                // N/m^3 on a face of volume h^3 for dt: -j w / (h^3 dt).
                let s = -j[c] / (cell_volume * dt_s);
                for &(node, w) in nodes {
                    state.source[c][node] += s * w;
                }
            }
        }
        // The totals, from the fields.
        for c in 0..3 {
            let taken: f64 = sum_in_order(&state.source[c]) * cell_volume * dt_s;
            from_fluid[c] -= taken;
            // NOTE: along a balanced axis a pressure gradient, uniform over each group (a
            // column along the axis, or the whole domain) and shared by open area, gives the
            // fluid back what the particles took from that group this step, so that their
            // weight is carried as the walls of a thin slab, or a container's floor, would
            // carry it (docs/COUPLING.md, "Gravity along a periodic axis").
            if !self.balance_groups[c].is_empty() && taken != 0.0 {
                let source = &mut state.source[c];
                report.periodic_scale_n_s[c] = abs_sum_in_order(source) * cell_volume * dt_s;
                let mut added = 0.0;
                for group in self.balance_groups[c].iter() {
                    let in_group: f64 = group.iter().map(|&(node, _)| source[node]).sum();
                    if in_group == 0.0 {
                        continue;
                    }
                    for &(node, share) in group {
                        let b = -in_group * share;
                        source[node] += b;
                        added += b;
                    }
                }
                report.periodic_balance_n_s[c] = added * cell_volume * dt_s;
                report.periodic_net_n_s[c] = sum_in_order(source) * cell_volume * dt_s;
            }
            grid.faces[c].ghosts.apply_copy(&mut state.source[c]);
        }
        state.source_revision += 1;
        report.momentum_to_particles_n_s = to_particles.into();
        report.momentum_from_fluid_n_s = from_fluid.into();
        report.mapped_volume_m3 = self.touched.iter().map(|&c| self.solid[c]).sum();

        // eps = 1 - solid / open volume; replaced in use only past the tolerance. Only the
        // cells holding solid now or in the fraction in use can differ.
        let cl = &grid.cells.layout;
        if self.in_use_revision != Some(state.coupling_revision) {
            self.in_use.clear();
            cl.for_each_real(|r| {
                let p = cl.index(r);
                if state.eps[p] != 1.0 {
                    self.in_use.push(p);
                }
            });
        }
        let (min_eps, cap, solid) = (
            self.params.min_fluid_fraction,
            &self.cells.capacity,
            &self.solid,
        );
        let mapped_eps = |p: usize| -> f64 {
            if cap[p] > 0.0 {
                1.0 - solid[p] / (cap[p] * cell_volume)
            } else {
                1.0
            }
        };
        let drift = self
            .touched
            .iter()
            .chain(&self.in_use)
            .map(|&p| (mapped_eps(p).max(min_eps) - state.eps[p]).abs())
            .fold(0.0, f64::max);
        let clamped = self
            .touched
            .iter()
            .filter(|&&p| mapped_eps(p) < min_eps)
            .count();
        if drift > self.params.fluid_fraction_tolerance {
            for &p in &self.in_use {
                state.eps[p] = 1.0;
            }
            for &p in &self.touched {
                state.eps[p] = mapped_eps(p).max(min_eps);
            }
            grid.cells.scalar_ghosts.apply(&mut state.eps, 1.0);
            state.coupling_revision += 1;
            self.in_use.clear();
            self.in_use
                .extend(self.touched.iter().filter(|&&p| state.eps[p] != 1.0));
            self.in_use_revision = Some(state.coupling_revision);
            report.fluid_fraction_updated = true;
            report.fluid_fraction_drift = 0.0;
        } else {
            report.fluid_fraction_drift = drift;
        }
        report.clamped_cells = clamped;
        Ok(report)
    }
}

/// The kernel nodes of a particle at `x` on `lattice`, weights renormalised over the nodes'
/// capacities. A particle whose kernel holds no node that can take anything (in a narrow gap of
/// a staircase wall, say) gets a kernel twice, then four times as wide. `None` after that.
fn kernel(
    grid: &FluidGrid,
    lattice: &Lattice,
    half_width: f64,
    x: &Point3<f64>,
    axis_nodes: &mut [Vec<(isize, f64)>; 3],
    nodes: &mut Vec<(usize, f64)>,
) -> Option<()> {
    let from_origin = x - grid.origin;
    for widen in [1.0, 2.0, 4.0] {
        let half_width = widen * half_width;
        let dims = lattice.layout.dims;
        for a in 0..3 {
            let out = &mut axis_nodes[a];
            out.clear();
            let h = grid.h[a];
            let s = from_origin[a] / h - lattice.shift[a];
            let w = half_width / h;
            let (lo, hi) = ((s - w).ceil() as isize, (s + w).floor() as isize);
            let n = dims[a] as isize;
            for i in lo..=hi {
                let weight = 1.0 - (s - i as f64).abs() / w;
                if weight <= 0.0 {
                    continue;
                }
                let i = if grid.periodic[a] {
                    i.rem_euclid(n)
                } else if (0..n).contains(&i) {
                    i
                } else {
                    continue;
                };
                out.push((i, weight));
            }
        }
        nodes.clear();
        let mut total = 0.0;
        for &(k, wk) in &axis_nodes[2] {
            for &(j, wj) in &axis_nodes[1] {
                for &(i, wi) in &axis_nodes[0] {
                    let p = lattice.layout.index([i, j, k]);
                    let w = wi * wj * wk * lattice.capacity[p];
                    if w > 0.0 {
                        nodes.push((p, w));
                        total += w;
                    }
                }
            }
        }
        if total <= 0.0 {
            continue;
        }
        for (_, w) in nodes.iter_mut() {
            *w /= total;
        }
        return Some(());
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Solid;
    use crate::grid::{GridSpec, Side};
    use cfddem_scene::WallTreatment;
    use nalgebra::Point2;

    /// A periodic box 6 x 5 x 3 cells of 20 um, with a cylinder along z in the middle.
    fn grid(with_cylinder: bool, treatment: WallTreatment) -> FluidGrid {
        grid_with(if with_cylinder { 1.2 } else { 0.0 }, treatment)
    }

    fn grid_with(cylinder_radius_cells: f64, treatment: WallTreatment) -> FluidGrid {
        let h = 20e-6;
        FluidGrid::build(&GridSpec {
            origin_m: Point3::origin(),
            length_m: [6.0 * h, 5.0 * h, 3.0 * h],
            cells: [6, 5, 3],
            sides: [
                [Side::Inlet([1e-3, 0.0, 0.0]), Side::Outlet(0.0)],
                [Side::Periodic; 2],
                [Side::Periodic; 2],
            ],
            solids: if cylinder_radius_cells > 0.0 {
                vec![Solid::Cylinder {
                    center_m: Point2::new(3.0 * h, 2.5 * h),
                    radius_m: cylinder_radius_cells * h,
                }]
            } else {
                Vec::new()
            },
            treatment,
        })
        .unwrap()
    }

    fn particle(id: u64, x: [f64; 3], j: [f64; 3]) -> ParticleState {
        ParticleState {
            id,
            position_m: x,
            velocity_m_s: [0.0; 3],
            radius_m: 10e-6,
            momentum_from_fluid_n_s: j,
        }
    }

    fn params(half_width_m: f64) -> MappingParams {
        MappingParams {
            half_width_m,
            half_width_diameters: None,
            min_fluid_fraction: 1e-6,
            fluid_fraction_tolerance: 0.0,
            volume_lead_s: 0.0,
            periodic_weight_axes: [false; 3],
            periodic_weight: PeriodicWeight::None,
        }
    }

    /// A deterministic spread of positions over the box (also next to the cylinder, the inlet
    /// and across the periodic seams), with momenta of every sign.
    fn scattered(n: usize, g: &FluidGrid) -> Vec<ParticleState> {
        let mut out = Vec::new();
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        while out.len() < n {
            let x = [
                next() * g.length[0],
                next() * g.length[1],
                next() * g.length[2],
            ];
            if g.solids.is_solid(&Point3::from(x)) {
                continue;
            }
            let j = [next() - 0.5, next() - 0.5, next() - 0.5].map(|v| v * 1e-15);
            out.push(particle(out.len() as u64, x, j));
        }
        out
    }

    #[test]
    fn volume_and_momentum_are_conserved_to_round_off_next_to_solids_and_sides() {
        for treatment in [WallTreatment::CutCell, WallTreatment::Staircase] {
            for half_width in [20e-6, 40e-6, 70e-6] {
                let g = grid(true, treatment);
                let mut state = FlowState::at_rest(&g);
                let mut mapper = ParticleMapper::new(&g, params(half_width));
                let ps = scattered(12, &g);
                let r = mapper.map(&g, &ps, &[], 1e-5, &mut state).unwrap();
                assert_eq!(r.clamped_cells, 0, "{treatment:?} {half_width}");
                // Conservation law: the cells hold the particles' volume, the sources remove
                // the particles' momentum, to round-off.
                assert!(
                    r.volume_error().abs() < 1e-13,
                    "{treatment:?} {half_width}: {r:?}"
                );
                assert!(
                    r.momentum_imbalance() < 1e-12,
                    "{treatment:?} {half_width}: {r:?}"
                );
                // The solid volume recomputed from eps agrees too (nothing clamped here).
                let cv = 8e-15;
                let mut from_eps = 0.0;
                g.cells.layout.for_each_real(|q| {
                    let p = g.cells.layout.index(q);
                    from_eps += (1.0 - state.eps[p]) * mapper.cells.capacity[p] * cv;
                });
                assert!(
                    (from_eps - r.particle_volume_m3).abs() < 1e-12 * r.particle_volume_m3,
                    "{from_eps} {}",
                    r.particle_volume_m3
                );
                // Nothing lands on a solid cell or a fixed face.
                g.cells.layout.for_each_real(|q| {
                    let p = g.cells.layout.index(q);
                    if mapper.cells.capacity[p] == 0.0 {
                        assert_eq!(state.eps[p], 1.0);
                    }
                });
                for c in 0..3 {
                    let f = &g.faces[c];
                    f.layout.for_each_real(|q| {
                        let p = f.layout.index(q);
                        if f.kind[p] != NodeKind::Active {
                            assert_eq!(state.source[c][p], 0.0);
                        }
                    });
                }
            }
        }
    }

    /// The conservation test on a polydisperse population: radii from 1 um to 10 um
    /// (log-spaced, a factor 10), with one kernel for all and with each particle's own
    /// (twice its diameter, floored at a cell), next to a cylinder, the inlet and the periodic
    /// seams. Conservation law: the cells hold the particles' volume and the sources remove
    /// their momentum, to round-off, whatever the sizes.
    #[test]
    fn mixed_sizes_conserve_volume_and_momentum_to_round_off() {
        for treatment in [WallTreatment::CutCell, WallTreatment::Staircase] {
            for (half_width, per_diameter) in [
                (20e-6, None),
                (40e-6, None),
                (40e-6, Some(2.0)),
                (70e-6, Some(3.0)),
            ] {
                let g = grid(true, treatment);
                let mut state = FlowState::at_rest(&g);
                let mut mapper = ParticleMapper::new(
                    &g,
                    MappingParams {
                        half_width_diameters: per_diameter,
                        ..params(half_width)
                    },
                );
                let mut ps = scattered(16, &g);
                let n = ps.len();
                for (i, p) in ps.iter_mut().enumerate() {
                    p.radius_m = 1e-6 * 10f64.powf(i as f64 / (n - 1) as f64);
                }
                // And one that just left: momentum, no volume.
                ps[3].radius_m = 0.0;
                let (lo, hi) = ps
                    .iter()
                    .filter(|p| p.radius_m > 0.0)
                    .fold((f64::INFINITY, 0.0f64), |(a, b), p| {
                        (a.min(p.radius_m), b.max(p.radius_m))
                    });
                assert!(hi / lo >= 9.99, "sizes span {}", hi / lo);
                let r = mapper.map(&g, &ps, &[], 1e-5, &mut state).unwrap();
                let volume: f64 = ps
                    .iter()
                    .map(|p| 4.0 / 3.0 * core::f64::consts::PI * p.radius_m.powi(3))
                    .sum();
                let at = format!("{treatment:?} {half_width} {per_diameter:?}");
                assert!(
                    (r.particle_volume_m3 - volume).abs() <= 1e-15 * volume,
                    "{at}: {r:?}"
                );
                assert!(r.volume_error().abs() < 1e-13, "{at}: {r:?}");
                assert!(r.momentum_imbalance() < 1e-12, "{at}: {r:?}");
                assert_eq!(r.clamped_cells, 0, "{at}");
                let cv = 8e-15;
                let mut from_eps = 0.0;
                g.cells.layout.for_each_real(|q| {
                    let p = g.cells.layout.index(q);
                    from_eps += (1.0 - state.eps[p]) * mapper.cells.capacity[p] * cv;
                });
                assert!(
                    (from_eps - volume).abs() < 1e-12 * volume,
                    "{at}: {from_eps} {volume}"
                );
            }
        }
    }

    /// Each particle's own kernel: a particle twice as large spreads over a kernel twice as
    /// wide. At a cell centre a tent of half-width m cells has normalised weights
    /// (1 - |i|/m) / m, so the peak solid fraction is V / (m h)^3: the same for both sizes
    /// (V and m^3 both grow 8 times), where one kernel for both makes it 8 times larger.
    #[test]
    fn a_larger_particle_spreads_over_its_own_wider_kernel() {
        let h = 20e-6;
        let g = FluidGrid::build(&GridSpec {
            origin_m: Point3::origin(),
            length_m: [16.0 * h; 3],
            cells: [16; 3],
            sides: [[Side::Periodic; 2]; 3],
            solids: Vec::new(),
            treatment: WallTreatment::CutCell,
        })
        .unwrap();
        let peak = |radius: f64, per_diameter: Option<f64>| -> f64 {
            let mut mapper = ParticleMapper::new(
                &g,
                MappingParams {
                    half_width_diameters: per_diameter,
                    ..params(40e-6)
                },
            );
            let mut state = FlowState::at_rest(&g);
            let mut p = particle(0, [8.5 * h; 3], [0.0; 3]);
            p.radius_m = radius;
            mapper.map(&g, &[p], &[], 1e-5, &mut state).unwrap();
            state.eps.iter().map(|e| 1.0 - e).fold(0.0, f64::max)
        };
        let own = peak(20e-6, Some(2.0)) / peak(10e-6, Some(2.0));
        assert!((own - 1.0).abs() < 1e-9, "{own}");
        let expected = 4.0 / 3.0 * core::f64::consts::PI * 1e-15 / (2.0 * h).powi(3);
        assert!((peak(10e-6, Some(2.0)) / expected - 1.0).abs() < 1e-9);
        let shared = peak(20e-6, None) / peak(10e-6, None);
        assert!((shared - 8.0).abs() < 1e-9, "{shared}");
    }

    #[test]
    fn a_particle_moving_across_cells_changes_the_fluid_fraction_continuously() {
        // Smoothness: the largest change of eps when the particle moves by 1 % of a cell is
        // about 1 % of its peak value (a Lipschitz kernel), and the peak with the default
        // kernel (2 d) is a few per cent of a cell, not the 52 % of a particle-centre mapping.
        let g = grid(false, WallTreatment::CutCell);
        let mut mapper = ParticleMapper::new(&g, params(40e-6));
        let mut prev: Option<Vec<f64>> = None;
        let mut peak: f64 = 0.0;
        let mut largest_step: f64 = 0.0;
        for s in 0..=300 {
            let x = [30e-6 + s as f64 * 0.2e-6, 50e-6, 30e-6];
            let mut state = FlowState::at_rest(&g);
            mapper
                .map(&g, &[particle(0, x, [0.0; 3])], &[], 1e-5, &mut state)
                .unwrap();
            for e in &state.eps {
                peak = peak.max(1.0 - e);
            }
            if let Some(p) = &prev {
                for (a, b) in p.iter().zip(&state.eps) {
                    largest_step = largest_step.max((a - b).abs());
                }
            }
            prev = Some(state.eps.clone());
        }
        let particle_share = 4.0 / 3.0 * core::f64::consts::PI * 1e-15 / 8e-15;
        assert!(
            peak < 0.1 * particle_share * 1.5,
            "peak solid fraction {peak}"
        );
        assert!(
            largest_step < 0.02 * peak,
            "step {largest_step} vs peak {peak}"
        );
    }

    #[test]
    fn cloud_in_cell_puts_a_centred_particle_into_its_cell() {
        // L = h is cloud-in-cell: a particle at a cell centre belongs to that cell alone.
        let g = grid(false, WallTreatment::CutCell);
        let mut mapper = ParticleMapper::new(&g, params(20e-6));
        let mut state = FlowState::at_rest(&g);
        let x = [50e-6, 50e-6, 30e-6];
        mapper
            .map(&g, &[particle(0, x, [0.0; 3])], &[], 1e-5, &mut state)
            .unwrap();
        let p = g.cells.layout.index([2, 2, 1]);
        let expected = 1.0 - 4.0 / 3.0 * core::f64::consts::PI * 1e-15 / 8e-15;
        assert!((state.eps[p] - expected).abs() < 1e-12, "{}", state.eps[p]);
    }

    #[test]
    fn the_fluid_fraction_in_use_changes_only_past_the_tolerance() {
        let g = grid(false, WallTreatment::CutCell);
        let mut mapper = ParticleMapper::new(
            &g,
            MappingParams {
                fluid_fraction_tolerance: 1e-3,
                volume_lead_s: 0.0,
                periodic_weight_axes: [false; 3],
                periodic_weight: PeriodicWeight::None,
                ..params(40e-6)
            },
        );
        let mut state = FlowState::at_rest(&g);
        let at = |x: f64| [particle(0, [x, 50e-6, 30e-6], [0.0; 3])];
        let r = mapper.map(&g, &at(50e-6), &[], 1e-5, &mut state).unwrap();
        assert!(r.fluid_fraction_updated);
        let rev = state.coupling_revision;
        // 20 nm: a fluid step's travel at 2 mm/s; eps moves by ~1e-4.
        let r = mapper
            .map(&g, &at(50.02e-6), &[], 1e-5, &mut state)
            .unwrap();
        assert!(
            !r.fluid_fraction_updated && r.fluid_fraction_drift > 0.0,
            "{r:?}"
        );
        assert_eq!(state.coupling_revision, rev);
        let r = mapper.map(&g, &at(52e-6), &[], 1e-5, &mut state).unwrap();
        assert!(r.fluid_fraction_updated, "{r:?}");
    }

    #[test]
    fn a_particle_inside_a_solid_is_an_error_naming_it() {
        // Deep in a cylinder of radius 2.4 cells: no fluid node even with the widest kernel.
        let g = grid_with(2.4, WallTreatment::Staircase);
        let mut mapper = ParticleMapper::new(&g, params(5e-6));
        let mut state = FlowState::at_rest(&g);
        let e = mapper
            .map(
                &g,
                &[particle(7, [60e-6, 50e-6, 30e-6], [0.0; 3])],
                &[],
                1e-5,
                &mut state,
            )
            .unwrap_err();
        assert!(e.to_string().contains("particle 7"), "{e}");
    }

    #[test]
    fn the_sums_that_skip_zeros_have_the_bits_of_the_full_sums() {
        // Fields mostly zero (both signs of zero), some all zero, terms of mixed sign and size,
        // and terms that cancel exactly: every bit equal, the sign of a zero result included.
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for case in 0..2000 {
            // Half the fields long and sparse (runs of zeros longer than a block), half short
            // and dense.
            let sparse = case % 2 == 1;
            let n = (next() % if sparse { 400 } else { 64 }) as usize;
            let values: Vec<f64> = (0..n)
                .map(|_| match next() % if sparse { 64 } else { 8 } {
                    0 => 0.0,
                    1 => -0.0,
                    2 => 1.5,
                    3 => -1.5,
                    4 | 5 if case % 3 == 0 => 0.0,
                    9.. => [0.0, -0.0][(next() % 2) as usize],
                    _ => {
                        (next() as f64 / u64::MAX as f64 - 0.5)
                            * 10f64.powi((next() % 20) as i32 - 10)
                    }
                })
                .collect();
            let full: f64 = values.iter().sum();
            let abs_full: f64 = values.iter().map(|v| v.abs()).sum();
            assert_eq!(
                sum_in_order(&values).to_bits(),
                full.to_bits(),
                "{values:?}"
            );
            assert_eq!(
                abs_sum_in_order(&values).to_bits(),
                abs_full.to_bits(),
                "{values:?}"
            );
        }
    }
}
