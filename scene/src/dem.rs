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

/// A plane wall: particles stay on the side the normal points to.
#[cfg_attr(test, derive(schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneWall {
    /// A point of the plane, m.
    pub point_m: [f64; 3],
    /// The plane's normal, towards the particles' side; any non-zero length.
    pub normal: [f64; 3],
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
    /// Seed of the placement's random numbers (runs are reproducible).
    #[serde(default)]
    pub seed: u64,
}

impl crate::Scene {
    /// The velocity of the fluid entering the domain, m/s: the velocity inlet at
    /// `fluid.finite_volume.boundaries.x_min` of a finite-volume fluid, or the uniform
    /// `fluid.flow` of a prescribed one; `None` for any other fluid (a shear flow, a periodic or
    /// pressure-driven x axis), and for a dry scene.
    pub fn fluid_inlet_velocity_m_s(&self) -> Option<[f64; 3]> {
        let fluid = self.fluid.as_ref()?;
        match fluid.solver {
            FluidSolverKind::FiniteVolume => {
                match &fluid.finite_volume.as_ref()?.boundaries.x_min {
                    FluidBoundary::VelocityInlet { velocity_m_s } => Some(*velocity_m_s),
                    _ => None,
                }
            }
            FluidSolverKind::PrescribedFlow => match fluid.flow {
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
    /// Contact material. Absent: particles do not touch (free particles).
    #[serde(default)]
    pub material: Option<MaterialSection>,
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
