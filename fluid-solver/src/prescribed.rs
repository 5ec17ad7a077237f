//! Prescribed flow: the fluid velocity is an analytic field given in the scene, unaffected by
//! the particles (one-way coupling). Drag is evaluated with the scene's drag law.

use cfddem_scene::{PrescribedFlow, Scene};
use coupling_protocol::drag::DragLaw;
use coupling_protocol::{FluidSample, ParticleState};

pub struct PrescribedFlowField {
    flow: PrescribedFlow,
    drag_law: DragLaw,
    density: f64,
    viscosity: f64,
}

impl PrescribedFlowField {
    pub fn from_scene(scene: &Scene) -> Self {
        Self {
            flow: scene.fluid.flow.clone(),
            drag_law: scene.coupling.drag_law,
            density: scene.fluid.density_kg_m3,
            viscosity: scene.fluid.viscosity_pa_s,
        }
    }

    /// Fluid velocity at `x`, m/s.
    pub fn velocity(&self, x: &[f64; 3]) -> [f64; 3] {
        match self.flow {
            PrescribedFlow::Uniform { velocity_m_s } => velocity_m_s,
            PrescribedFlow::Shear { rate_1_s, z0_m } => [rate_1_s * (x[2] - z0_m), 0.0, 0.0],
        }
    }

    /// The fluid sample and drag for one particle (seed eqs. 19-21).
    pub fn sample(&self, p: &ParticleState) -> FluidSample {
        let u = self.velocity(&p.position_m);
        let slip = [
            u[0] - p.velocity_m_s[0],
            u[1] - p.velocity_m_s[1],
            u[2] - p.velocity_m_s[2],
        ];
        let speed = (slip[0] * slip[0] + slip[1] * slip[1] + slip[2] * slip[2]).sqrt();
        let k = self
            .drag_law
            .coefficient(2.0 * p.radius_m, speed, self.density, self.viscosity);
        FluidSample {
            id: p.id,
            fluid_velocity_m_s: u,
            fluid_fraction: 1.0,
            pressure_gradient_pa_m: [0.0; 3],
            drag_coefficient_n_s_m: k,
            drag_force_n: [k * slip[0], k * slip[1], k * slip[2]],
        }
    }
}
