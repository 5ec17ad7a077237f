//! The coupling protocol shared by every engine of the nZVI CFD-DEM co-simulation: message
//! layouts, the handshake, the iceoryx2 transport behind a [`CouplingEndpoint`], the scene
//! schema both engines read, drag laws, and recorded exchanges.
//!
//! The wire format is specified language-neutrally in `PROTOCOL.md`.

pub mod checkpoint;
pub mod cli;
pub mod conformance;
pub mod drag;
pub mod endpoint;
pub mod handshake;
pub mod messages;
pub mod progress;
pub mod record;
pub mod scene;

pub use endpoint::{CouplingEndpoint, CouplingError, DemEndpoint, EndpointConfig, FluidEndpoint};
pub use handshake::{Handshake, HandshakeRefusal, Role};
pub use messages::{
    ControlKind, ControlMessage, FluidSample, ParticleState, StepHeader, PROTOCOL_VERSION,
};
pub use record::{ExchangeRecorder, Frame, Recording, Tolerance};
pub use scene::Scene;

#[cfg(test)]
pub(crate) mod test_support {
    pub const MINIMAL_SCENE: &str = r#"
[run]
name = "t"
end_time_s = 1e-4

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
capacity = 4
positions_m = [[0.0, 0.0, 0.0]]
"#;
}
