//! `[dem]`: the contact material and its named models, the walls, Coulomb repulsion,
//! insertion, and the inlet and outlet planes.

use crate::{FluidBoundary, FluidSolverKind, PrescribedFlow};
use serde::{Deserialize, Serialize};

/// Contact material of the particles (the paper's Table 3) and of the walls.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSection {
    /// Particle shear modulus G, Pa. The paper: 1e7.
    pub shear_modulus_pa: f64,
    /// Particle Poisson ratio. The paper: 0.25.
    pub poisson_ratio: f64,
    /// Coefficient of restitution, in (0, 1]. The paper: 0.55.
    pub restitution: f64,
    /// Coulomb friction coefficient. The paper: 0.8.
    pub friction: f64,
    /// Surface energy density gamma (the paper's SED), J/m^2, for JKR between particles
    /// (paper eqs. 3-4). 0 = plain Hertz-Mindlin. The paper: 0.001-0.1.
    #[serde(default)]
    pub surface_energy_j_m2: f64,
    /// Linear cohesion energy density K between particles and walls (paper eq. 14), J/m^3.
    /// 0 = none. The paper gives no value; our assumption must be stated by the scene.
    #[serde(default)]
    pub wall_cohesion_j_m3: f64,
    /// The normal law between particles by name (`"hertz"` or `"jkr"`). Absent: `"jkr"` when
    /// `surface_energy_j_m2` > 0, else `"hertz"`; read it through [`Self::normal_model`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal_model: Option<NormalModel>,
    /// The cohesion of the particle-wall contact by name (`"none"` or `"linear"`). Absent:
    /// `"linear"` when `wall_cohesion_j_m3` > 0, else `"none"`; read it through
    /// [`Self::wall_cohesion_model`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_cohesion_model: Option<WallCohesionModel>,
}

impl MaterialSection {
    /// The particle-particle normal law: the named one, or the one the values imply.
    pub fn normal_model(&self) -> NormalModel {
        self.normal_model
            .unwrap_or(if self.surface_energy_j_m2 > 0.0 {
                NormalModel::Jkr
            } else {
                NormalModel::Hertz
            })
    }

    /// The particle-wall cohesion: the named one, or the one the values imply.
    pub fn wall_cohesion_model(&self) -> WallCohesionModel {
        self.wall_cohesion_model
            .unwrap_or(if self.wall_cohesion_j_m3 > 0.0 {
                WallCohesionModel::Linear
            } else {
                WallCohesionModel::None
            })
    }
}

/// `dem.material.normal_model`: the normal law between two particles (docs/DEM.md, "Force
/// models").
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NormalModel {
    /// `"hertz"`: Hertz-Mindlin without adhesion (paper eqs. 6-13).
    Hertz,
    /// `"jkr"`: Hertz-Mindlin with the JKR normal law of paper eqs. 3-4; needs
    /// `surface_energy_j_m2` > 0.
    Jkr,
}

/// `dem.material.wall_cohesion_model`: the cohesion added to the Hertz-Mindlin particle-wall
/// contact (docs/DEM.md, "Force models").
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WallCohesionModel {
    /// `"none"`: plain Hertz-Mindlin against the walls.
    None,
    /// `"linear"`: F = K A of paper eq. 14 on top; needs `wall_cohesion_j_m3` > 0.
    Linear,
}

/// A named particle or wall material (`[[dem.materials]]`, docs/DEM.md, "Materials"): its
/// elastic constants and density, and optionally its own contact values. The default material
/// is `[dem.material]` with `particles.density_kg_m3`, named `"default"`.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedMaterial {
    /// The name particles, walls and pairs refer to it by: 1-64 characters from A-Z a-z 0-9
    /// - _, unique, not `"default"` (the name of `[dem.material]`).
    pub name: String,
    /// Shear modulus G, Pa.
    pub shear_modulus_pa: f64,
    /// Poisson ratio.
    pub poisson_ratio: f64,
    /// Density of its particles, kg/m^3 (unused by a material only walls are made of).
    pub density_kg_m3: f64,
    /// Its restitution with itself and, where the partner agrees, with others. Absent:
    /// `dem.material.restitution`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restitution: Option<f64>,
    /// Its friction coefficient, as `restitution`. Absent: `dem.material.friction`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<f64>,
    /// Its JKR surface energy density, J/m^2, as `restitution`. Absent:
    /// `dem.material.surface_energy_j_m2`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface_energy_j_m2: Option<f64>,
    /// Its particle-wall cohesion energy density (paper eq. 14), J/m^3, as `restitution`.
    /// Absent: `dem.material.wall_cohesion_j_m3`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_cohesion_j_m3: Option<f64>,
}

/// The interaction values of one pair of materials (`[[dem.pairs]]`), as LIGGGHTS'
/// per-type-pair matrices: each value given here holds for every contact between the two
/// (particle-particle, or a particle of one against a wall of the other). A value left out, or
/// a pair with no entry, takes the two materials' own value when they agree; where they
/// differ, the pair must give it (docs/DEM.md, "Materials").
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialPair {
    /// The two materials by name (`"default"`: `[dem.material]`); the same name twice is the
    /// material with itself. Each pair at most once, in either order.
    pub materials: [String; 2],
    /// Coefficient of restitution of the pair, in (0, 1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restitution: Option<f64>,
    /// Coulomb friction coefficient of the pair.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<f64>,
    /// JKR surface energy density of the pair between particles, J/m^2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface_energy_j_m2: Option<f64>,
    /// Linear cohesion energy density (paper eq. 14) of a particle of one against a wall of
    /// the other, J/m^3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_cohesion_j_m3: Option<f64>,
}

/// A plane wall: particles stay on the side the normal points to.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneWall {
    /// A point of the plane, m.
    pub point_m: [f64; 3],
    /// The plane's normal, towards the particles' side; any non-zero length.
    pub normal: [f64; 3],
    /// The wall's material by name (`[[dem.materials]]`). Absent: `"default"`, the rigid wall
    /// with `[dem.material]`'s values. A named material makes the wall elastic (its G and nu
    /// enter E* and G*, paper eqs. 5 and 13) and its pair values apply.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub material: Option<String>,
}

/// A solid cylinder along z (a soil grain of the paper's slab), centre (x, y).
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderWall {
    /// The axis's (x, y), m; inside the domain.
    pub center_m: [f64; 2],
    /// Radius, m. The paper: 0.25e-3.
    pub radius_m: f64,
    /// The cylinder's material by name, as `dem.planes[].material`. Absent: `"default"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub material: Option<String>,
}

/// Coulomb repulsion between charged particles (paper eq. 15).
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoulombSection {
    /// Charge of every particle, C. The paper: 1e-15 to 1e-14.
    pub charge_c: f64,
    /// Interaction cutoff, m. Must exceed the contact range (a particle diameter).
    pub cutoff_m: f64,
    /// Debye screening length, m (groundwater electrolyte). Absent: unscreened, as the paper.
    #[serde(default)]
    pub debye_length_m: Option<f64>,
    /// Recompute the Coulomb forces every this many DEM steps and hold them in between
    /// (multi-rate: the long-range force changes on the time particles take to move a fraction
    /// of their spacing, far longer than a contact). Default 1: every step.
    #[serde(default = "one")]
    pub refresh_every_steps: u64,
    /// Which periodic copies of a partner act (the paper's eq. 15 gives no range). Default
    /// `"sum"`: every image within the cutoff.
    #[serde(default)]
    pub images: CoulombImages,
    /// Relative permittivity eps_r of the medium between the particles, -: the force and the
    /// energy are divided by it. Default 1: vacuum, the paper's k_e = 8.988e9 N m^2 C^-2 as
    /// printed; water is about 78.5 at 25 C.
    #[serde(default = "unit_permittivity")]
    pub relative_permittivity: f64,
}

/// The periodic images a Coulomb pair sums (`dem.coulomb.images`); docs/DEM.md has what each
/// means physically and costs.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum CoulombImages {
    /// `"sum"`: every periodic image of the partner within the cutoff (a periodic lattice of
    /// copies of the domain).
    #[default]
    Sum,
    /// `"nearest"`: the minimum image only, one per pair, if within the cutoff.
    Nearest,
    /// `"none"`: the direct separation of the two particles, no image at all (an isolated
    /// domain; particles still wrap through the periodic sides).
    #[serde(rename = "none")]
    FreeSpace,
}

/// `dem.max_overlap_fraction` when the scene leaves it out.
pub const DEFAULT_MAX_OVERLAP_FRACTION: f64 = 0.1;

fn default_max_overlap_fraction() -> f64 {
    DEFAULT_MAX_OVERLAP_FRACTION
}

fn one() -> u64 {
    1
}

fn unit_permittivity() -> f64 {
    1.0
}

/// Particles entering through a plane x = const.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InsertionSection {
    /// x of the insertion plane, m. The paper: 0.3e-3 (0.3 mm from the inlet).
    pub plane_x_m: f64,
    /// Particles per second. The paper gives none; our assumption: 1000.
    pub rate_per_s: f64,
    /// Initial velocity of inserted particles, m/s. Absent: the fluid's inlet velocity, as
    /// the paper's particles enter (the velocity inlet at `fluid.finite_volume.boundaries.x_min`
    /// of a finite-volume fluid, or the uniform `fluid.flow` of a prescribed one), so that the
    /// inlet velocity is written once; a scene whose fluid has neither must give it. Read it
    /// through [`crate::Scene::insertion_velocity_m_s`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_m_s: Option<[f64; 3]>,
    /// Seed of the placement's random numbers and of the diameters drawn from
    /// `size_distribution` (runs are reproducible, for any thread count).
    #[serde(default)]
    pub seed: u64,
    /// The diameters of inserted particles, drawn with `seed` (docs/DEM.md, "Size
    /// distributions"). Absent: every inserted particle has `particles.diameter_m`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size_distribution: Option<SizeDistribution>,
}

/// `dem.insertion.size_distribution`: a number distribution of particle diameters, bounded, so
/// that the smallest particle (the Rayleigh time step) and the largest (the neighbour search,
/// the Coulomb contact range) are known before the run starts.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum SizeDistribution {
    /// Discrete sizes: a particle has diameter `diameters_m[k]` with probability
    /// `number_fractions[k]` (fractions of the number of particles, >= 0, summing to 1).
    Discrete {
        diameters_m: Vec<f64>,
        number_fractions: Vec<f64>,
    },
    /// Log-normal by number: ln d is normal, of median `median_m` and geometric standard
    /// deviation `geometric_std` (> 1; ln of it is the standard deviation of ln d), truncated to
    /// [`min_m`, `max_m`] (both required, holding at least 1 % of the untruncated distribution).
    LogNormal {
        median_m: f64,
        geometric_std: f64,
        min_m: f64,
        max_m: f64,
    },
}

impl SizeDistribution {
    /// The smallest and the largest diameter the distribution can produce, m.
    pub fn diameter_range_m(&self) -> (f64, f64) {
        match self {
            SizeDistribution::Discrete { diameters_m, .. } => (
                diameters_m.iter().copied().fold(f64::INFINITY, f64::min),
                diameters_m.iter().copied().fold(0.0, f64::max),
            ),
            SizeDistribution::LogNormal { min_m, max_m, .. } => (*min_m, *max_m),
        }
    }

    /// The untruncated log-normal CDF at `d`: Phi((ln d - ln median) / ln sigma_g), with
    /// Phi(z) = erfc(-z / sqrt 2) / 2.
    fn log_normal_cdf(median_m: f64, geometric_std: f64, d: f64) -> f64 {
        let z = (d / median_m).ln() / geometric_std.ln();
        0.5 * libm::erfc(-z / core::f64::consts::SQRT_2)
    }

    /// The probability that a drawn diameter is at most `d_m`: the distribution's cumulative
    /// number fraction (for the log-normal, the truncated one).
    pub fn cdf(&self, d_m: f64) -> f64 {
        match self {
            SizeDistribution::Discrete {
                diameters_m,
                number_fractions,
            } => {
                let total: f64 = number_fractions.iter().sum();
                let below: f64 = diameters_m
                    .iter()
                    .zip(number_fractions)
                    .filter(|(d, _)| **d <= d_m)
                    .map(|(_, f)| f)
                    .sum();
                below / total
            }
            &SizeDistribution::LogNormal {
                median_m,
                geometric_std,
                min_m,
                max_m,
            } => {
                let f = |d: f64| Self::log_normal_cdf(median_m, geometric_std, d);
                let (lo, hi) = (f(min_m), f(max_m));
                ((f(d_m.clamp(min_m, max_m)) - lo) / (hi - lo)).clamp(0.0, 1.0)
            }
        }
    }

    /// The share of the untruncated log-normal within [`min_m`, `max_m`] (1 for a discrete
    /// distribution); validation asks for at least 1 %.
    pub fn truncated_share(&self) -> f64 {
        match self {
            SizeDistribution::Discrete { .. } => 1.0,
            &SizeDistribution::LogNormal {
                median_m,
                geometric_std,
                min_m,
                max_m,
            } => {
                Self::log_normal_cdf(median_m, geometric_std, max_m)
                    - Self::log_normal_cdf(median_m, geometric_std, min_m)
            }
        }
    }

    /// The diameter of cumulative probability `u` in [0, 1), m: the smallest listed diameter
    /// whose cumulative fraction exceeds `u` (discrete), or the truncated log-normal's quantile,
    /// found by bisection of [`Self::cdf`] on ln d to the last bit. A uniform `u` gives a
    /// diameter of this distribution.
    pub fn quantile_m(&self, u: f64) -> f64 {
        match self {
            SizeDistribution::Discrete {
                diameters_m,
                number_fractions,
            } => {
                let total: f64 = number_fractions.iter().sum();
                let mut below = 0.0;
                for (d, f) in diameters_m.iter().zip(number_fractions) {
                    below += f / total;
                    if *f > 0.0 && u < below {
                        return *d;
                    }
                }
                // Round-off left the fractions' sum just under u: the last size drawn.
                let last = number_fractions.iter().rposition(|f| *f > 0.0);
                diameters_m[last.unwrap_or(diameters_m.len() - 1)]
            }
            &SizeDistribution::LogNormal { min_m, max_m, .. } => {
                let (mut lo, mut hi) = (min_m.ln(), max_m.ln());
                loop {
                    let mid = 0.5 * (lo + hi);
                    if mid <= lo || mid >= hi {
                        break;
                    }
                    if self.cdf(mid.exp()) <= u {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                hi.exp().clamp(min_m, max_m)
            }
        }
    }
}

impl crate::Scene {
    /// The smallest and the largest particle diameter of the run, m: the initial particles'
    /// (`particles.diameters_m`, or `particles.diameter_m`), and the inserted ones'
    /// (`dem.insertion.size_distribution`'s bounds, or `particles.diameter_m`). The Rayleigh time step
    /// is taken at the smallest, the neighbour search and the contact range at the largest.
    pub fn diameter_range_m(&self) -> (f64, f64) {
        let p = &self.particles;
        let distribution = self
            .dem
            .insertion
            .as_ref()
            .and_then(|i| i.size_distribution.as_ref());
        let mut range = (f64::INFINITY, 0.0f64);
        let mut take = |d: f64| range = (range.0.min(d), range.1.max(d));
        // The initial particles, each its own size (`particles.diameters_m`).
        (0..p.positions_m.len()).for_each(|i| take(p.diameter_of(i)));
        match distribution {
            Some(s) => {
                let (lo, hi) = s.diameter_range_m();
                take(lo);
                take(hi);
            }
            None => take(p.diameter_m),
        }
        range
    }

    /// The velocity of the fluid entering the domain, m/s: the velocity inlet at
    /// `fluid.finite_volume.boundaries.x_min` of a finite-volume fluid, or the uniform
    /// `fluid.flow` of a prescribed one; `None` for any other fluid (a shear flow, a periodic or
    /// pressure-driven x axis).
    pub fn fluid_inlet_velocity_m_s(&self) -> Option<[f64; 3]> {
        match self.fluid.solver {
            FluidSolverKind::FiniteVolume => {
                match &self.fluid.finite_volume.as_ref()?.boundaries.x_min {
                    FluidBoundary::VelocityInlet { velocity_m_s } => Some(*velocity_m_s),
                    _ => None,
                }
            }
            FluidSolverKind::PrescribedFlow => match self.fluid.flow {
                PrescribedFlow::Uniform { velocity_m_s } => Some(velocity_m_s),
                PrescribedFlow::Shear { .. } => None,
            },
        }
    }

    /// The velocity inserted particles start with, m/s: `dem.insertion.velocity_m_s`, or the
    /// fluid's inlet velocity ([`Self::fluid_inlet_velocity_m_s`]) when the scene leaves it
    /// out. `None` without `[dem.insertion]`; validation refuses an insertion with neither.
    pub fn insertion_velocity_m_s(&self) -> Option<[f64; 3]> {
        let insertion = self.dem.insertion.as_ref()?;
        insertion
            .velocity_m_s
            .or_else(|| self.fluid_inlet_velocity_m_s())
    }
}

#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemSection {
    /// Contact material, the default one (`"default"`) of particles and walls. Absent:
    /// particles do not touch (free particles).
    #[serde(default)]
    pub material: Option<MaterialSection>,
    /// Further materials, for particles (`particles.materials`) and walls
    /// (`dem.planes[].material`); they need `[dem.material]`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub materials: Vec<NamedMaterial>,
    /// Interaction values per pair of materials, as LIGGGHTS' per-type-pair matrices. A value
    /// a pair leaves out, or a pair with no entry, takes the two materials' own value where
    /// they agree; where they differ the pair must give it (docs/DEM.md, "Materials").
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pairs: Vec<MaterialPair>,
    /// Plane walls.
    #[serde(default)]
    pub planes: Vec<PlaneWall>,
    /// Solid cylinders along z: the soil grains (the fluid sees them too).
    #[serde(default)]
    pub cylinders: Vec<CylinderWall>,
    #[serde(default)]
    pub coulomb: Option<CoulombSection>,
    #[serde(default)]
    pub insertion: Option<InsertionSection>,
    /// Particles whose centre passes x > outlet_x_m leave the model (counted as exited).
    #[serde(default)]
    pub outlet_x_m: Option<f64>,
    /// Particles whose centre passes x < inlet_x_m leave the model upstream, through the inlet
    /// face (counted as exited_inlet), as EDEM deletes particles leaving its domain. Absent: a
    /// particle there is outside the domain and stops the run.
    #[serde(default)]
    pub inlet_x_m: Option<f64>,
    /// Largest overlap of two particles the engine accepts at any moment, as a fraction of the
    /// smaller radius; a larger one stops the run, naming the pair. Default 0.1 (our
    /// assumption: 10 % is far beyond what a resolved contact reaches at a time step below the
    /// Rayleigh time step, so more means the step is too long or the impact too fast); raise
    /// it for impacts meant to be that hard.
    #[serde(default = "default_max_overlap_fraction")]
    pub max_overlap_fraction: f64,
    /// Allow coupling.dt_dem_s above the Rayleigh time step (unstable contacts: tests only).
    #[serde(default)]
    pub allow_dt_above_rayleigh: bool,
    /// Allow a Coulomb cutoff shorter than the contact range (cuts the force inside contacts).
    #[serde(default)]
    pub allow_short_coulomb_cutoff: bool,
}

impl Default for DemSection {
    fn default() -> Self {
        Self {
            material: None,
            materials: Vec::new(),
            pairs: Vec::new(),
            planes: Vec::new(),
            cylinders: Vec::new(),
            coulomb: None,
            insertion: None,
            outlet_x_m: None,
            inlet_x_m: None,
            max_overlap_fraction: DEFAULT_MAX_OVERLAP_FRACTION,
            allow_dt_above_rayleigh: false,
            allow_short_coulomb_cutoff: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{parse, MATERIAL, MINIMAL};

    /// The insertion velocity is written once: left out, it is the fluid's inlet velocity
    /// (prescribed or finite-volume); given, it is taken as given; a fluid without an inlet
    /// velocity makes it required, naming the key.
    #[test]
    fn the_insertion_velocity_is_the_inlet_velocity_unless_given() {
        let domain = "\n[domain]\nmin_m = [-1e-3, -1e-3, -1e-3]\nmax_m = [1e-3, 1e-3, 1e-3]\n";
        let insertion = |velocity: &str| {
            format!("{domain}[dem.insertion]\nplane_x_m = 0.0\nrate_per_s = 10\n{velocity}")
        };
        let uniform = MINIMAL.replace(
            "viscosity_pa_s = 0.001",
            "viscosity_pa_s = 0.001\nflow = { kind = \"uniform\", velocity_m_s = [0.003, 0.0, -0.001] }",
        );
        let s = parse(&format!("{uniform}{}", insertion(""))).unwrap();
        assert_eq!(s.insertion_velocity_m_s(), Some([0.003, 0.0, -0.001]));
        let given = insertion("velocity_m_s = [0.0, 1e-4, 0.0]\n");
        let s = parse(&format!("{uniform}{given}")).unwrap();
        assert_eq!(s.insertion_velocity_m_s(), Some([0.0, 1e-4, 0.0]));
        assert_eq!(
            parse(&format!("{uniform}{domain}"))
                .unwrap()
                .insertion_velocity_m_s(),
            None
        );

        let finite_volume = MINIMAL.replace(
            "viscosity_pa_s = 0.001",
            "viscosity_pa_s = 0.001\nsolver = \"finite-volume\"\n\
             [fluid.finite_volume]\ncell_size_m = 2e-4\nmode = \"steady\"\n\
             [fluid.finite_volume.boundaries]\n\
             x_min = { kind = \"velocity-inlet\", velocity_m_s = [0.02, 0.0, 0.0] }\n\
             x_max = { kind = \"pressure-outlet\" }\ny_min = { kind = \"wall\" }\n\
             y_max = { kind = \"wall\" }\nz_min = { kind = \"wall\" }\nz_max = { kind = \"wall\" }",
        );
        let s = parse(&format!("{finite_volume}{}", insertion(""))).unwrap();
        assert_eq!(s.insertion_velocity_m_s(), Some([0.02, 0.0, 0.0]));
        // No inlet velocity to take: an x_min wall, or a shear flow.
        let walled = finite_volume.replace(
            "x_min = { kind = \"velocity-inlet\", velocity_m_s = [0.02, 0.0, 0.0] }",
            "x_min = { kind = \"wall\" }",
        );
        let shear = MINIMAL.replace(
            "viscosity_pa_s = 0.001",
            "viscosity_pa_s = 0.001\nflow = { kind = \"shear\", rate_1_s = 10.0, z0_m = 0.0 }",
        );
        for fluid in [walled, shear] {
            let msg = parse(&format!("{fluid}{}", insertion("")))
                .unwrap_err()
                .to_string();
            assert!(
                msg.contains("`dem.insertion.velocity_m_s` = (absent): must be given"),
                "{msg}"
            );
            parse(&format!("{fluid}{given}")).unwrap();
        }
    }

    /// A scene with an insertion, and `extra` appended to `[dem.insertion]`.
    fn with_sizes(extra: &str) -> Result<crate::Scene, crate::SceneError> {
        let uniform = MINIMAL.replace(
            "viscosity_pa_s = 0.001",
            "viscosity_pa_s = 0.001\nflow = { kind = \"uniform\", velocity_m_s = [0.003, 0.0, 0.0] }",
        );
        parse(&format!(
            "{uniform}\n[domain]\nmin_m = [-1e-3, -1e-3, -1e-3]\nmax_m = [1e-3, 1e-3, 1e-3]\n\
             [dem.insertion]\nplane_x_m = 0.0\nrate_per_s = 10\n{extra}"
        ))
    }

    /// Each bad value of `dem.insertion.size_distribution` is refused naming its key.
    #[test]
    fn bad_size_distributions_are_refused_naming_the_key() {
        const AT: &str = "dem.insertion.size_distribution";
        let log_normal = |median: &str, sigma: &str, lo: &str, hi: &str| {
            format!("size_distribution = {{ kind = \"log-normal\", median_m = {median}, geometric_std = {sigma}, min_m = {lo}, max_m = {hi} }}")
        };
        let discrete = |d: &str, f: &str| {
            format!("size_distribution = {{ kind = \"discrete\", diameters_m = {d}, number_fractions = {f} }}")
        };
        for (extra, key) in [
            (discrete("[]", "[]"), format!("{AT}.diameters_m")),
            (
                discrete("[1e-5, 2e-5]", "[1.0]"),
                format!("{AT}.number_fractions"),
            ),
            (
                discrete("[1e-5, -2e-5]", "[0.5, 0.5]"),
                format!("{AT}.diameters_m[1]"),
            ),
            (
                discrete("[1e-5, 2e-5]", "[1.5, -0.5]"),
                format!("{AT}.number_fractions[0]"),
            ),
            (
                discrete("[1e-5, 2e-5]", "[0.5, 0.4]"),
                format!("{AT}.number_fractions"),
            ),
            (
                log_normal("0.0", "1.5", "1e-5", "4e-5"),
                format!("{AT}.median_m"),
            ),
            (
                log_normal("2e-5", "1.0", "1e-5", "4e-5"),
                format!("{AT}.geometric_std"),
            ),
            (
                log_normal("2e-5", "1.5", "-1e-5", "4e-5"),
                format!("{AT}.min_m"),
            ),
            (
                log_normal("2e-5", "1.5", "1e-5", "inf"),
                format!("{AT}.max_m"),
            ),
            (
                log_normal("2e-5", "1.5", "4e-5", "1e-5"),
                format!("{AT}.max_m"),
            ),
            // Both bounds far in the upper tail: almost none of the distribution is left.
            (
                log_normal("2e-5", "1.2", "1e-4", "2e-4"),
                format!("{AT}.max_m"),
            ),
            // Wider than the domain's 2 mm.
            (
                log_normal("2e-5", "1.5", "1e-5", "3e-3"),
                "dem.insertion.plane_x_m".to_owned(),
            ),
        ] {
            let msg = with_sizes(&extra).unwrap_err().to_string();
            assert!(msg.contains(&format!("`{key}` = ")), "{extra}: {msg}");
        }
        let bad_kind = with_sizes("size_distribution = { kind = \"normal\", median_m = 1e-5 }")
            .unwrap_err()
            .to_string();
        assert!(bad_kind.contains("size_distribution"), "{bad_kind}");
        with_sizes(&log_normal("2e-5", "1.5", "1e-5", "4e-5")).unwrap();
        with_sizes(&discrete("[1e-5, 1e-4]", "[0.9, 0.1]")).unwrap();
    }

    /// The range of the run's diameters: the distribution's bounds, and `particles.diameter_m`
    /// only where particles have it (initial particles, or insertion without a distribution).
    #[test]
    fn the_diameter_range_spans_what_the_run_can_hold() {
        let s = with_sizes("size_distribution = { kind = \"discrete\", diameters_m = [5e-6, 50e-6], number_fractions = [0.5, 0.5] }").unwrap();
        assert_eq!(s.diameter_range_m(), (5e-6, 50e-6));
        let s = with_sizes("size_distribution = { kind = \"discrete\", diameters_m = [30e-6, 50e-6], number_fractions = [0.5, 0.5] }").unwrap();
        assert_eq!(
            s.diameter_range_m(),
            (20e-6, 50e-6),
            "the initial particle's 20 um"
        );
        let s = with_sizes("").unwrap();
        assert_eq!(s.diameter_range_m(), (20e-6, 20e-6));
        // Initial particles keep particles.diameter_m: 25 um apart they do not overlap,
        // however large the inserted ones may be.
        let two = with_sizes("size_distribution = { kind = \"discrete\", diameters_m = [5e-6, 50e-6], number_fractions = [0.5, 0.5] }")
            .map(|_| ())
            .and_then(|_| {
                let text = format!(
                    "{}\n",
                    MINIMAL.replace(
                        "positions_m = [[0.0, 0.0, 0.0]]",
                        "positions_m = [[0.0, 0.0, 0.0], [25e-6, 0.0, 0.0]]"
                    )
                );
                parse(&format!(
                    "{text}[domain]\nmin_m = [-1e-3, -1e-3, -1e-3]\nmax_m = [1e-3, 1e-3, 1e-3]\n\
                     [dem.insertion]\nplane_x_m = 0.0\nrate_per_s = 10\nvelocity_m_s = [0.0, 0.0, 0.0]\n\
                     size_distribution = {{ kind = \"discrete\", diameters_m = [5e-6, 50e-6], number_fractions = [0.5, 0.5] }}\n"
                ))
            });
        assert!(two.is_ok(), "{:?}", two.err());
    }

    /// The log-normal's CDF and quantile against the analytic values: at the median the CDF is
    /// 1/2, at median x sigma_g it is Phi(1) = 0.841344746... (Abramowitz & Stegun, Table
    /// 26.1); truncated, it is (F(d) - F(min)) / (F(max) - F(min)); the quantile inverts it to
    /// round-off. The discrete quantile steps at the cumulative fractions.
    #[test]
    fn the_log_normal_cdf_and_quantile_match_the_analytic_values() {
        let wide = SizeDistribution::LogNormal {
            median_m: 20e-6,
            geometric_std: 1.5,
            min_m: 1e-9,
            max_m: 1.0,
        };
        assert!((wide.cdf(20e-6) - 0.5).abs() < 1e-12);
        assert!((wide.cdf(30e-6) - 0.841_344_746_068_543).abs() < 1e-12);
        let cut = SizeDistribution::LogNormal {
            median_m: 20e-6,
            geometric_std: 1.5,
            min_m: 20e-6,
            max_m: 30e-6,
        };
        // F(min) = 1/2, F(max) = Phi(1): F(median x sigma^0.5) = Phi(0.5) = 0.691462461...
        let expected = (0.691_462_461_274_013 - 0.5) / (0.841_344_746_068_543 - 0.5);
        assert!((cut.cdf(20e-6 * 1.5f64.sqrt()) - expected).abs() < 1e-12);
        assert_eq!(cut.cdf(10e-6), 0.0);
        assert_eq!(cut.cdf(40e-6), 1.0);
        for u in [0.0, 1e-9, 0.25, 0.5, 0.9, 0.999_999] {
            let d = cut.quantile_m(u);
            assert!((20e-6..=30e-6).contains(&d), "{u}: {d}");
            assert!((cut.cdf(d) - u).abs() < 1e-12, "{u}: {d} {}", cut.cdf(d));
        }
        let discrete = SizeDistribution::Discrete {
            diameters_m: vec![10e-6, 20e-6, 40e-6],
            number_fractions: vec![0.25, 0.0, 0.75],
        };
        assert_eq!(discrete.quantile_m(0.0), 10e-6);
        assert_eq!(discrete.quantile_m(0.249), 10e-6);
        assert_eq!(discrete.quantile_m(0.25), 40e-6);
        assert_eq!(discrete.quantile_m(0.999_999_999), 40e-6);
        assert_eq!(discrete.cdf(20e-6), 0.25);
        assert_eq!(discrete.diameter_range_m(), (10e-6, 40e-6));
    }

    /// Scenes without the model keys keep their meaning: the law follows from the values, as
    /// before the keys existed; a named law that agrees with its values is taken as named.
    #[test]
    fn material_models_default_to_what_the_values_imply() {
        let material = |extra: &str| {
            let s = parse(&format!("{MINIMAL}{MATERIAL}{extra}")).unwrap();
            let m = s.dem.material.unwrap();
            (m.normal_model(), m.wall_cohesion_model())
        };
        use NormalModel::*;
        use WallCohesionModel::Linear;
        assert_eq!(material(""), (Hertz, WallCohesionModel::None));
        assert_eq!(
            material("surface_energy_j_m2 = 0.1\nwall_cohesion_j_m3 = 1e3\n"),
            (Jkr, Linear)
        );
        assert_eq!(
            material("normal_model = \"jkr\"\nsurface_energy_j_m2 = 0.1\nwall_cohesion_model = \"linear\"\nwall_cohesion_j_m3 = 1e3\n"),
            (Jkr, Linear)
        );
        assert_eq!(
            material("normal_model = \"hertz\"\nwall_cohesion_model = \"none\"\n"),
            (Hertz, WallCohesionModel::None)
        );
    }
}
