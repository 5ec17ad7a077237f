//! Prescribed flow: the fluid velocity is an analytic field given in the scene, unaffected by
//! the particles (one-way coupling). Drag is evaluated with the scene's drag law.

use cfddem_scene::{PrescribedFlow, Scene};
use coupling_protocol::{FluidAtParticle, FluidSample, Medium, ParticleState};
use nalgebra::{Point3, Vector3};

pub struct PrescribedFlowField {
    flow: PrescribedFlow,
    medium: Medium,
}

impl PrescribedFlowField {
    pub fn from_scene(scene: &Scene) -> Self {
        const WET: &str = "the fluid engine refuses a scene without [fluid] at start (run.rs)";
        Self {
            flow: scene.fluid.as_ref().expect(WET).flow.clone(),
            medium: scene.medium().expect(WET),
        }
    }

    /// Fluid velocity at `x`, m/s.
    pub fn velocity(&self, x: &Point3<f64>) -> Vector3<f64> {
        Vector3::from(self.flow.velocity_at(&(*x).into()))
    }

    /// The fluid sample and drag for one particle (paper eqs. 19-22).
    pub fn sample(&self, p: &ParticleState) -> FluidSample {
        let at = FluidAtParticle {
            velocity_m_s: self.velocity(&Point3::from(p.position_m)).into(),
            fluid_fraction: 1.0,
            pressure_gradient_pa_m: [0.0; 3],
        };
        FluidSample::for_particle(p, at, &self.medium)
    }
}
