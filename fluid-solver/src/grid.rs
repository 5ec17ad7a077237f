//! The staggered (MAC) Cartesian grid: pressure and fluid fraction at cell centres, each
//! velocity component on the faces normal to it. Solids are masked out of the background grid.
//!
//! Every field is stored in a padded array (one ghost layer on each side of each axis), so the
//! interior stencils need no branches; ghost values are refilled from [`GhostRule`]s (periodic
//! copy, no-slip mirror, inlet value, zero gradient, outlet pressure).
//!
//! Wall treatment (`WallTreatment`):
//! - `CutCell`: a face is an unknown when its centre is in the fluid; its flux counts only its
//!   open area (the fraction of the face outside every solid), so continuity and the pressure
//!   equation see the true open geometry (symmetric, as Ng, Min & Gibou, JCP 228, 2009). The
//!   viscous stress toward a solid neighbour uses the true wall position: the no-slip value
//!   u = 0 is imposed at distance theta*h along the grid line (the ghost-fluid Dirichlet
//!   treatment of Gibou, Fedkiw, Cheng & Kang, JCP 176, 2002), not at the neighbour node.
//! - `Staircase`: a cell is solid when its centre is; a face is open only between two fluid
//!   cells; walls sit on cell faces (theta = 1/2 tangentially). Kept for comparison.

use crate::geometry::{Solid, SolidSet};
use cfddem_scene::WallTreatment;
use nalgebra::{Point3, Vector3};

/// "No unknown here".
pub const NONE: u32 = u32::MAX;

/// Smallest wall fraction theta used in the viscous wall link: a node closer to the wall than
/// 1 % of a cell is treated as 1 % away (it moves the wall by < 0.01 h).
pub const MIN_WALL_FRACTION: f64 = 0.01;

/// Samples per face edge for open-area fractions, and per cell edge for open volumes.
const FACE_SAMPLES: usize = 64;
const CELL_SAMPLES: usize = 16;

/// The boundary condition of one side of the domain box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Side {
    Periodic,
    /// Uniform velocity, m/s.
    Inlet([f64; 3]),
    /// Fixed pressure, Pa; zero-gradient velocity.
    Outlet(f64),
    /// No-slip wall at rest.
    Wall,
}

/// Everything needed to build a grid (from a scene, or directly in tests).
#[derive(Debug, Clone)]
pub struct GridSpec {
    /// Lower corner of the domain, m.
    pub origin_m: Point3<f64>,
    /// Edge lengths of the domain, m.
    pub length_m: [f64; 3],
    pub cells: [usize; 3],
    /// sides[axis][0 = low, 1 = high].
    pub sides: [[Side; 2]; 3],
    pub solids: Vec<Solid>,
    pub treatment: WallTreatment,
}

/// A padded structured index space: real indices 0..dims[a], ghosts at -1 and dims[a].
#[derive(Debug, Clone)]
pub struct Layout {
    pub dims: [usize; 3],
    pub pdims: [usize; 3],
    pub stride: [usize; 3],
    pub len: usize,
}

impl Layout {
    fn new(dims: [usize; 3]) -> Self {
        let pdims = dims.map(|d| d + 2);
        Layout {
            dims,
            pdims,
            stride: [1, pdims[0], pdims[0] * pdims[1]],
            len: pdims[0] * pdims[1] * pdims[2],
        }
    }

    /// Padded index of real index (i, j, k) (each may be -1 or dims[a]).
    #[inline]
    pub fn index(&self, r: [isize; 3]) -> usize {
        ((r[0] + 1) as usize)
            + ((r[1] + 1) as usize) * self.stride[1]
            + ((r[2] + 1) as usize) * self.stride[2]
    }

    /// Real index of a padded index.
    pub fn coords(&self, p: usize) -> [isize; 3] {
        let i = p % self.pdims[0];
        let j = (p / self.pdims[0]) % self.pdims[1];
        let k = p / (self.pdims[0] * self.pdims[1]);
        [i as isize - 1, j as isize - 1, k as isize - 1]
    }

    pub fn is_real(&self, r: [isize; 3]) -> bool {
        (0..3).all(|a| r[a] >= 0 && r[a] < self.dims[a] as isize)
    }

    /// Calls `f` with every real index, x fastest.
    pub fn for_each_real(&self, mut f: impl FnMut([isize; 3])) {
        for k in 0..self.dims[2] as isize {
            for j in 0..self.dims[1] as isize {
                for i in 0..self.dims[0] as isize {
                    f([i, j, k]);
                }
            }
        }
    }

    /// Calls `f` with every real index whose `axis` coordinate is `at`, in the order of
    /// [`Layout::for_each_real`] (so that sums over a plane come out the same either way).
    pub fn for_each_in_plane(&self, axis: usize, at: isize, mut f: impl FnMut([isize; 3])) {
        let range = |a: usize| {
            if a == axis {
                at..at + 1
            } else {
                0..self.dims[a] as isize
            }
        };
        for k in range(2) {
            for j in range(1) {
                for i in range(0) {
                    f([i, j, k]);
                }
            }
        }
    }
}

/// How a node of a padded field gets its value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeKind {
    /// An unknown: advanced by the momentum equation.
    Active,
    /// A fixed value (inlet, wall, inside a solid).
    Fixed,
    /// A ghost, refilled from a [`GhostRule`] (or unused: corners).
    Ghost,
}

/// ghost = a * field[src] + b.
#[derive(Debug, Clone, Copy)]
pub struct GhostRule {
    pub dst: u32,
    pub src: u32,
    pub a: f64,
    pub b: f64,
}

/// How the ghosts of one padded field are filled: first the rules of the non-periodic sides
/// (sources are real nodes), then, axis by axis, the ghost planes of each periodic axis are
/// copied whole (ghosts of the other axes included) from the opposite real planes, which also
/// fills every corner that involves a periodic axis.
#[derive(Debug, Clone)]
pub struct Ghosts {
    pub rules: Vec<GhostRule>,
    periodic: [bool; 3],
    layout: Layout,
    /// Padded index -> its rule, `NONE` if it has none.
    rule_of: Vec<u32>,
}

impl Ghosts {
    fn new(layout: &Layout, periodic: [bool; 3], rules: Vec<GhostRule>) -> Self {
        let mut rule_of = vec![NONE; layout.len];
        for (i, r) in rules.iter().enumerate() {
            rule_of[r.dst as usize] = i as u32;
        }
        Ghosts {
            rules,
            periodic,
            layout: layout.clone(),
            rule_of,
        }
    }

    /// Fills the ghosts of `field`; `b_scale` multiplies the rule constants (0 for increments).
    pub fn apply(&self, field: &mut [f64], b_scale: f64) {
        for r in &self.rules {
            field[r.dst as usize] = r.a * field[r.src as usize] + b_scale * r.b;
        }
        self.copy_periodic(field);
    }

    /// Fills the ghosts with plain copies of their sources (a = 1, b = 0): for derived fields
    /// such as gradients, extrapolated with zero gradient at non-periodic sides.
    pub fn apply_copy(&self, field: &mut [f64]) {
        for r in &self.rules {
            field[r.dst as usize] = field[r.src as usize];
        }
        self.copy_periodic(field);
    }

    fn copy_periodic(&self, field: &mut [f64]) {
        for a in 0..3 {
            self.copy_periodic_axis(field, a);
        }
    }

    /// Copies the ghost planes of periodic axis `a` only (nothing if `a` is not periodic).
    pub fn copy_periodic_axis(&self, field: &mut [f64], a: usize) {
        let l = &self.layout;
        let [p0, p1, p2] = l.pdims;
        {
            if !self.periodic[a] {
                return;
            }
            let d = l.dims[a];
            match a {
                0 => {
                    for row in 0..p1 * p2 {
                        let base = row * p0;
                        field[base] = field[base + d];
                        field[base + d + 1] = field[base + 1];
                    }
                }
                1 => {
                    for k in 0..p2 {
                        let base = k * l.stride[2];
                        field.copy_within(base + d * p0..base + (d + 1) * p0, base);
                        field.copy_within(base + p0..base + 2 * p0, base + (d + 1) * p0);
                    }
                }
                _ => {
                    let plane = l.stride[2];
                    field.copy_within(d * plane..(d + 1) * plane, 0);
                    field.copy_within(plane..2 * plane, (d + 1) * plane);
                }
            }
        }
    }

    /// Where ghost `p` takes its value from: ghost = a * field[src] + b. `src` may itself be a
    /// ghost (resolve again). `None` for a corner of two non-periodic sides with no rule.
    pub fn source(&self, p: usize) -> Option<(usize, f64, f64)> {
        let r = self.rule_of[p];
        if r != NONE {
            let g = self.rules[r as usize];
            return Some((g.src as usize, g.a, g.b));
        }
        let c = self.layout.coords(p);
        let mut q = c;
        for a in 0..3 {
            let d = self.layout.dims[a] as isize;
            if self.periodic[a] && (c[a] < 0 || c[a] >= d) {
                q[a] = c[a].rem_euclid(d);
            }
        }
        (q != c).then(|| (self.layout.index(q), 1.0, 0.0))
    }
}

/// An active velocity node next to a solid: its viscous stencil toward the wall is replaced.
#[derive(Debug, Clone, Copy)]
pub struct WallNode {
    /// Padded index in its component's field.
    pub node: u32,
    /// sum over wall directions of 1/h_d^2: the regular stencil's (0 - u_P)/h^2 terms, removed.
    pub regular: f64,
    /// sum over wall directions of 1/(theta h_d^2): the no-slip links at the true wall, 1/m^2.
    pub wall: f64,
    /// The six links (-x, +x, -y, +y, -z, +z): 0 where regular, else 1/(theta h^2).
    pub links: [f64; 6],
}

/// The faces normal to one axis, carrying that velocity component.
#[derive(Debug, Clone)]
pub struct FaceSet {
    pub axis: usize,
    pub layout: Layout,
    pub kind: Vec<NodeKind>,
    /// Initial / fixed value of every node, m/s.
    pub fixed_value: Vec<f64>,
    /// Padded index -> unknown number in this component (`NONE` if not active).
    pub unknown: Vec<u32>,
    pub n_unknown: usize,
    /// Open area (aperture times face area), m^2; ghosts copied across periodic pairs.
    pub open_area: Vec<f64>,
    /// Runs of active nodes along x: [start, end) padded indices.
    pub spans: Vec<(u32, u32)>,
    pub wall_nodes: Vec<WallNode>,
    pub ghosts: Ghosts,
    /// Nodes fixed because a solid covers them (not a domain side).
    pub in_solid: Vec<bool>,
}

/// The cells: pressure unknowns and fluid-fraction field.
#[derive(Debug, Clone)]
pub struct CellSet {
    pub layout: Layout,
    /// Padded index -> pressure unknown (`NONE` for cells with no open face).
    pub unknown: Vec<u32>,
    /// Pressure unknown -> padded index.
    pub cell_of: Vec<u32>,
    /// Ghosts of the pressure (outlet: Dirichlet on the face, b = 2 p_out).
    pub pressure_ghosts: Ghosts,
    /// Ghosts of cell scalars without a boundary value (fluid fraction): copy or wrap.
    pub scalar_ghosts: Ghosts,
    /// Per pressure unknown: padded index of its low face in each component's layout.
    pub low_face: Vec<[u32; 3]>,
    /// Geometric open volume fraction of each real cell (1 fluid, 0 solid).
    pub open_volume: Vec<f64>,
    /// 1 where the cell centre lies in a solid.
    pub solid_mask: Vec<u8>,
}

#[derive(Debug, thiserror::Error)]
pub enum GridError {
    #[error("the grid has no fluid cell: the solids cover the whole domain")]
    NoFluid,
    #[error("a velocity inlet needs a pressure outlet for the mass to leave")]
    InletWithoutOutlet,
    #[error("axis {axis}: one side is periodic and the other is not")]
    UnpairedPeriodic { axis: usize },
    #[error("axis {axis} has {cells} cells: a non-periodic axis needs at least 1 and a periodic one at least 2 (or 1 with nothing varying along it)")]
    TooFewCells { axis: usize, cells: usize },
}

/// The grid: geometry, topology and boundary rules. Immutable during a run.
#[derive(Debug, Clone)]
pub struct FluidGrid {
    pub n: [usize; 3],
    pub h: [f64; 3],
    pub origin: Point3<f64>,
    pub length: [f64; 3],
    pub periodic: [bool; 3],
    pub sides: [[Side; 2]; 3],
    pub treatment: WallTreatment,
    pub solids: SolidSet,
    pub faces: [FaceSet; 3],
    pub cells: CellSet,
    /// Human-readable warnings (unresolved throats), also logged.
    pub warnings: Vec<String>,
}

impl FluidGrid {
    pub fn build(spec: &GridSpec) -> Result<FluidGrid, GridError> {
        let n = spec.cells;
        let h: [f64; 3] = core::array::from_fn(|a| spec.length_m[a] / n[a] as f64);
        let mut periodic = [false; 3];
        for a in 0..3 {
            let lo = spec.sides[a][0] == Side::Periodic;
            let hi = spec.sides[a][1] == Side::Periodic;
            if lo != hi {
                return Err(GridError::UnpairedPeriodic { axis: a });
            }
            periodic[a] = lo;
            if n[a] == 0 {
                return Err(GridError::TooFewCells { axis: a, cells: 0 });
            }
        }
        let has_inlet = spec
            .sides
            .iter()
            .flatten()
            .any(|s| matches!(s, Side::Inlet(_)));
        let has_outlet = spec
            .sides
            .iter()
            .flatten()
            .any(|s| matches!(s, Side::Outlet(_)));
        if has_inlet && !has_outlet {
            return Err(GridError::InletWithoutOutlet);
        }
        let solids = SolidSet {
            solids: spec.solids.clone(),
            periods: core::array::from_fn(|a| periodic[a].then_some(spec.length_m[a])),
        };
        let mut grid = FluidGrid {
            n,
            h,
            origin: spec.origin_m,
            length: spec.length_m,
            periodic,
            sides: spec.sides,
            treatment: spec.treatment,
            solids,
            faces: core::array::from_fn(|_| FaceSet::empty()),
            cells: CellSet::empty(),
            warnings: Vec::new(),
        };
        grid.cells = grid.build_cells_geometry();
        for c in 0..3 {
            grid.faces[c] = grid.build_faces(c);
        }
        grid.finish_cells();
        if grid.cells.cell_of.is_empty() {
            return Err(GridError::NoFluid);
        }
        let hxy = h[0].max(h[1]);
        for (i, j, gap) in grid.solids.narrow_throats(hxy, 2.0) {
            let w = format!(
                "the throat between solids {i} and {j} is {gap:.3e} m wide, {:.2} cells of {hxy:.3e} m: fewer than 2 cells cannot resolve the flow through it (refine the grid)",
                gap / hxy
            );
            tracing::warn!("{w}");
            grid.warnings.push(w);
        }
        Ok(grid)
    }

    /// Position of a real (or ghost) cell centre, m.
    pub fn cell_center(&self, r: [isize; 3]) -> Point3<f64> {
        self.node_position(r, Vector3::repeat(0.5))
    }

    /// Position of a face node of component `c`, m.
    pub fn face_position(&self, c: usize, r: [isize; 3]) -> Point3<f64> {
        let mut shift = Vector3::repeat(0.5);
        shift[c] = 0.0;
        self.node_position(r, shift)
    }

    /// origin + (r + shift) h, axis by axis: node `r` of a lattice offset by `shift` cells.
    fn node_position(&self, r: [isize; 3], shift: Vector3<f64>) -> Point3<f64> {
        let index = Vector3::from(r.map(|i| i as f64));
        self.origin + (index + shift).component_mul(&Vector3::from(self.h))
    }

    /// Number of real cells.
    pub fn cell_count(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }

    /// Number of pressure unknowns (cells with an open face).
    pub fn fluid_cell_count(&self) -> usize {
        self.cells.cell_of.len()
    }

    /// Real cell index along `axis` wrapped into range for periodic axes; `None` outside.
    fn wrap(&self, axis: usize, i: isize) -> Option<isize> {
        let n = self.n[axis] as isize;
        if (0..n).contains(&i) {
            Some(i)
        } else if self.periodic[axis] {
            Some(i.rem_euclid(n))
        } else {
            None
        }
    }

    fn cell_is_fluid(&self, r: [isize; 3]) -> bool {
        !self.solids.is_solid(&self.cell_center(r))
    }

    fn build_cells_geometry(&self) -> CellSet {
        let layout = Layout::new(self.n);
        let mut open_volume = vec![0.0; layout.len];
        let mut solid_mask = vec![0u8; layout.len];
        let cell_size = Vector3::from(self.h);
        layout.for_each_real(|r| {
            let p = layout.index(r);
            let x = self.cell_center(r);
            let solid = self.solids.is_solid(&x);
            solid_mask[p] = solid as u8;
            open_volume[p] = match self.treatment {
                WallTreatment::CutCell => self.solids.open_fraction(&x, &cell_size, CELL_SAMPLES),
                WallTreatment::Staircase => (!solid) as u8 as f64,
            };
        });
        let mut pressure_ghosts = Vec::new();
        let mut scalar_ghosts = Vec::new();
        for (p, r) in ghosts_of(&layout) {
            if self.touches_periodic(&layout, r) {
                continue;
            }
            let Some(a) = single_ghost_axis(&layout, r) else {
                let s = self.corner_source(&layout, r) as u32;
                pressure_ghosts.push(GhostRule {
                    dst: p as u32,
                    src: s,
                    a: 1.0,
                    b: 0.0,
                });
                scalar_ghosts.push(GhostRule {
                    dst: p as u32,
                    src: s,
                    a: 1.0,
                    b: 0.0,
                });
                continue;
            };
            let low = r[a] < 0;
            let mut src = r;
            src[a] = if low { 0 } else { self.n[a] as isize - 1 };
            let s = layout.index(src) as u32;
            let side = self.sides[a][usize::from(!low)];
            let rule = match side {
                // p on the outlet face = (ghost + interior) / 2 = p_out.
                Side::Outlet(p_out) => GhostRule {
                    dst: p as u32,
                    src: s,
                    a: -1.0,
                    b: 2.0 * p_out,
                },
                _ => GhostRule {
                    dst: p as u32,
                    src: s,
                    a: 1.0,
                    b: 0.0,
                },
            };
            pressure_ghosts.push(rule);
            scalar_ghosts.push(GhostRule {
                dst: p as u32,
                src: s,
                a: 1.0,
                b: 0.0,
            });
        }
        let pressure_ghosts = Ghosts::new(&layout, self.periodic, pressure_ghosts);
        let scalar_ghosts = Ghosts::new(&layout, self.periodic, scalar_ghosts);
        CellSet {
            layout,
            unknown: Vec::new(),
            cell_of: Vec::new(),
            pressure_ghosts,
            scalar_ghosts,
            low_face: Vec::new(),
            open_volume,
            solid_mask,
        }
    }

    fn build_faces(&self, c: usize) -> FaceSet {
        let mut dims = self.n;
        if !self.periodic[c] {
            dims[c] += 1;
        }
        let layout = Layout::new(dims);
        let len = layout.len;
        let mut kind = vec![NodeKind::Ghost; len];
        let mut fixed_value = vec![0.0; len];
        let mut open_area = vec![0.0; len];
        let mut in_solid = vec![false; len];
        let area: f64 = (0..3).filter(|&a| a != c).map(|a| self.h[a]).product();
        let mut face_size = Vector3::from(self.h);
        face_size[c] = 0.0;
        layout.for_each_real(|r| {
            let p = layout.index(r);
            let x = self.face_position(c, r);
            let centre_fluid = !self.solids.is_solid(&x);
            // Cells on either side (None outside a non-periodic side).
            let mut rl = r;
            rl[c] -= 1;
            let left = self.wrap(c, rl[c]).map(|i| {
                let mut q = rl;
                q[c] = i;
                q
            });
            let right = self.wrap(c, r[c]).map(|i| {
                let mut q = r;
                q[c] = i;
                q
            });
            let boundary = if left.is_none() {
                Some(self.sides[c][0])
            } else if right.is_none() {
                Some(self.sides[c][1])
            } else {
                None
            };
            let open = match self.treatment {
                WallTreatment::CutCell => centre_fluid,
                WallTreatment::Staircase => {
                    left.is_none_or(|q| self.cell_is_fluid(q))
                        && right.is_none_or(|q| self.cell_is_fluid(q))
                }
            };
            open_area[p] = area
                * match self.treatment {
                    WallTreatment::CutCell => {
                        self.solids.open_fraction(&x, &face_size, FACE_SAMPLES)
                    }
                    WallTreatment::Staircase => open as u8 as f64,
                };
            in_solid[p] = !open;
            kind[p] = NodeKind::Fixed;
            match boundary {
                Some(Side::Inlet(v)) => fixed_value[p] = if open { v[c] } else { 0.0 },
                Some(Side::Wall) | Some(Side::Periodic) => {}
                Some(Side::Outlet(_)) | None => {
                    if open {
                        kind[p] = NodeKind::Active;
                    }
                }
            }
            if boundary.is_some() && open {
                in_solid[p] = false;
            }
        });
        // Ghost rules.
        let mut ghosts = Vec::new();
        for (p, r) in ghosts_of(&layout) {
            if self.touches_periodic(&layout, r) {
                continue;
            }
            let Some(a) = single_ghost_axis(&layout, r) else {
                let s = self.corner_source(&layout, r);
                ghosts.push(GhostRule {
                    dst: p as u32,
                    src: s as u32,
                    a: 1.0,
                    b: 0.0,
                });
                continue;
            };
            let low = r[a] < 0;
            let mut src = r;
            src[a] = if low { 0 } else { dims[a] as isize - 1 };
            let s = layout.index(src) as u32;
            let rule = if a == c {
                // Beyond a boundary face along the normal: zero gradient (read only at outlets).
                GhostRule {
                    dst: p as u32,
                    src: s,
                    a: 1.0,
                    b: 0.0,
                }
            } else {
                match self.sides[a][usize::from(!low)] {
                    // The wall (or inlet) is half a cell away: the mean of ghost and node is
                    // the wall (inlet) value.
                    Side::Wall => GhostRule {
                        dst: p as u32,
                        src: s,
                        a: -1.0,
                        b: 0.0,
                    },
                    Side::Inlet(v) => GhostRule {
                        dst: p as u32,
                        src: s,
                        a: -1.0,
                        b: 2.0 * v[c],
                    },
                    Side::Outlet(_) | Side::Periodic => GhostRule {
                        dst: p as u32,
                        src: s,
                        a: 1.0,
                        b: 0.0,
                    },
                }
            };
            ghosts.push(rule);
        }
        let ghosts = Ghosts::new(&layout, self.periodic, ghosts);
        // Open areas of periodic ghosts (the divergence reads the high face of the last cell).
        ghosts.copy_periodic(&mut open_area);
        // Unknown numbering and runs of active nodes.
        let mut unknown = vec![NONE; len];
        let mut n_unknown = 0usize;
        let mut spans = Vec::new();
        for k in 0..dims[2] as isize {
            for j in 0..dims[1] as isize {
                let mut start: Option<usize> = None;
                for i in 0..=dims[0] as isize {
                    let active =
                        i < dims[0] as isize && kind[layout.index([i, j, k])] == NodeKind::Active;
                    let p = layout.index([i, j, k]);
                    if active {
                        unknown[p] = n_unknown as u32;
                        n_unknown += 1;
                        start.get_or_insert(p);
                    } else if let Some(s) = start.take() {
                        spans.push((s as u32, p as u32));
                    }
                }
            }
        }
        // Viscous wall links toward solid neighbours.
        let mut wall_nodes = Vec::new();
        layout.for_each_real(|r| {
            let p = layout.index(r);
            if kind[p] != NodeKind::Active {
                return;
            }
            let x = self.face_position(c, r);
            let mut links = [0.0; 6];
            let (mut regular, mut wall) = (0.0, 0.0);
            for d in 0..3 {
                for (s, step) in [-1isize, 1].into_iter().enumerate() {
                    let mut q = r;
                    q[d] += step;
                    // Across a periodic side the neighbour is its image (a grain cut by the
                    // side is solid on both); `q` itself stays unwrapped for the geometry.
                    let mut image = q;
                    if self.periodic[d] {
                        image[d] = image[d].rem_euclid(layout.dims[d] as isize);
                    }
                    if !layout.is_real(image) || !in_solid[layout.index(image)] {
                        continue;
                    }
                    let theta = match self.treatment {
                        WallTreatment::CutCell => {
                            let y = self.face_position(c, q);
                            self.solids.wall_fraction(&x, &y).max(MIN_WALL_FRACTION)
                        }
                        WallTreatment::Staircase => {
                            if d == c {
                                1.0
                            } else {
                                0.5
                            }
                        }
                    };
                    let k = 1.0 / (theta * self.h[d] * self.h[d]);
                    links[2 * d + s] = k;
                    regular += 1.0 / (self.h[d] * self.h[d]);
                    wall += k;
                }
            }
            if wall > 0.0 {
                wall_nodes.push(WallNode {
                    node: p as u32,
                    regular,
                    wall,
                    links,
                });
            }
        });
        FaceSet {
            axis: c,
            layout,
            kind,
            fixed_value,
            unknown,
            n_unknown,
            open_area,
            spans,
            wall_nodes,
            ghosts,
            in_solid,
        }
    }

    /// Whether ghost `r` lies outside a periodic axis (filled by the periodic plane copies).
    fn touches_periodic(&self, layout: &Layout, r: [isize; 3]) -> bool {
        (0..3).any(|a| self.periodic[a] && (r[a] < 0 || r[a] >= layout.dims[a] as isize))
    }

    /// Source of a ghost outside the real range along two or three axes (read only by the
    /// averaging of advecting velocities and by sampling): periodic axes wrapped, the others
    /// clamped (zero gradient).
    fn corner_source(&self, layout: &Layout, r: [isize; 3]) -> usize {
        let q: [isize; 3] = core::array::from_fn(|a| {
            let d = layout.dims[a] as isize;
            if self.periodic[a] {
                r[a].rem_euclid(d)
            } else {
                r[a].clamp(0, d - 1)
            }
        });
        layout.index(q)
    }

    /// Pressure unknowns: every cell with an active face.
    fn finish_cells(&mut self) {
        let layout = self.cells.layout.clone();
        let mut unknown = vec![NONE; layout.len];
        let mut cell_of = Vec::new();
        layout.for_each_real(|r| {
            let mut has = false;
            for c in 0..3 {
                let f = &self.faces[c];
                for off in [0isize, 1] {
                    let mut q = r;
                    q[c] += off;
                    if self.periodic[c] {
                        q[c] = q[c].rem_euclid(self.n[c] as isize);
                    }
                    if f.kind[f.layout.index(q)] == NodeKind::Active {
                        has = true;
                    }
                }
            }
            if has {
                let p = layout.index(r);
                unknown[p] = cell_of.len() as u32;
                cell_of.push(p as u32);
            }
        });
        self.cells.low_face = cell_of
            .iter()
            .map(|&p| {
                let r = layout.coords(p as usize);
                core::array::from_fn(|c| self.faces[c].layout.index(r) as u32)
            })
            .collect();
        self.cells.unknown = unknown;
        self.cells.cell_of = cell_of;
    }

    /// The (left, right) padded cell indices of face node `p` of component `c` (the ghost cell
    /// beyond a boundary face).
    #[inline]
    pub fn face_cells(&self, c: usize, p: usize) -> (usize, usize) {
        let r = self.faces[c].layout.coords(p);
        let mut l = r;
        l[c] -= 1;
        (self.cells.layout.index(l), self.cells.layout.index(r))
    }

    /// Total open volume of the fluid, m^3.
    pub fn fluid_volume(&self) -> f64 {
        let v = self.h[0] * self.h[1] * self.h[2];
        let mut sum = 0.0;
        self.cells
            .layout
            .for_each_real(|r| sum += self.cells.open_volume[self.cells.layout.index(r)] * v);
        sum
    }
}

impl FaceSet {
    fn empty() -> Self {
        FaceSet {
            axis: 0,
            layout: Layout::new([0; 3]),
            kind: Vec::new(),
            fixed_value: Vec::new(),
            unknown: Vec::new(),
            n_unknown: 0,
            open_area: Vec::new(),
            spans: Vec::new(),
            wall_nodes: Vec::new(),
            ghosts: Ghosts::new(&Layout::new([0; 3]), [false; 3], Vec::new()),
            in_solid: Vec::new(),
        }
    }
}

impl CellSet {
    fn empty() -> Self {
        CellSet {
            layout: Layout::new([0; 3]),
            unknown: Vec::new(),
            cell_of: Vec::new(),
            pressure_ghosts: Ghosts::new(&Layout::new([0; 3]), [false; 3], Vec::new()),
            scalar_ghosts: Ghosts::new(&Layout::new([0; 3]), [false; 3], Vec::new()),
            low_face: Vec::new(),
            open_volume: Vec::new(),
            solid_mask: Vec::new(),
        }
    }
}

/// Every ghost (padded, non-real) index with its real coordinates.
fn ghosts_of(layout: &Layout) -> Vec<(usize, [isize; 3])> {
    (0..layout.len)
        .map(|p| (p, layout.coords(p)))
        .filter(|(_, r)| !layout.is_real(*r))
        .collect()
}

/// The one axis along which `r` is outside the real range, or `None` for corners.
fn single_ghost_axis(layout: &Layout, r: [isize; 3]) -> Option<usize> {
    let out: Vec<usize> = (0..3)
        .filter(|&a| r[a] < 0 || r[a] >= layout.dims[a] as isize)
        .collect();
    (out.len() == 1).then(|| out[0])
}

#[cfg(test)]
mod tests {
    use super::Layout;

    #[test]
    fn a_plane_visits_the_real_indices_on_it_in_the_order_of_the_whole_grid() {
        let layout = Layout::new([4, 3, 2]);
        for axis in 0..3 {
            for at in 0..layout.dims[axis] as isize {
                let mut whole = Vec::new();
                layout.for_each_real(|r| {
                    if r[axis] == at {
                        whole.push(r);
                    }
                });
                let mut plane = Vec::new();
                layout.for_each_in_plane(axis, at, |r| plane.push(r));
                assert_eq!(plane, whole, "axis {axis}, at {at}");
            }
        }
    }
}
