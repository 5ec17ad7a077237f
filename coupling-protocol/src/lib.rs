//! The wire of the nZVI CFD-DEM co-simulation, shared by every engine: message layouts, the
//! handshake, the iceoryx2 transport behind a [`CouplingEndpoint`], recorded exchanges, and the
//! drag laws both sides evaluate. It knows no scene file, no engine and no tool
//! (`docs/ARCHITECTURE.md`).
//!
//! The wire format is specified language-neutrally in `PROTOCOL.md`.

pub mod drag;
pub mod endpoint;
pub mod handshake;
mod logging;
pub mod messages;
pub mod pace;
pub mod ports;
pub mod record;

pub use endpoint::{
    CouplingEndpoint, CouplingError, DemEndpoint, EndpointConfig, FluidEndpoint, OpenEndpoint,
};
pub use handshake::{CaseTerms, Handshake, HandshakeRefusal, Role};
pub use messages::{
    shown_reason, ControlKind, ControlMessage, FluidAtParticle, FluidSample, Medium, ParticleState,
    StepHeader, PROTOCOL_VERSION,
};
pub use record::{ExchangeRecorder, Frame, Recording, Tolerance};
