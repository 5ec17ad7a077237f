//! The bulk message types exchanged every coupling step.
//!
//! Every type here is `#[repr(C)]`, contains only fixed-size plain fields, and derives
//! [`ZeroCopySend`]: it is written in place into a loaned iceoryx2 sample by the sender and read
//! in place by the receiver. The byte layouts are specified in `PROTOCOL.md`; the
//! `layout_matches_protocol_md` test pins them.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Version of the wire protocol. Bumped whenever a layout, a service name or the step sequence
/// changes. Checked in the handshake.
pub const PROTOCOL_VERSION: u32 = 1;

/// Header of every bulk message: which coupling step it belongs to, and its simulated time.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("cfddem::StepHeader")]
#[repr(C)]
pub struct StepHeader {
    /// Coupling step index `n` (fluid steps since t = 0).
    pub step: u64,
    /// Simulated time of the state the message describes, seconds.
    pub time_s: f64,
}

/// One particle's state, DEM -> fluid. Records are sent in the DEM's particle order; the fluid
/// answers in the same order.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("cfddem::ParticleState")]
#[repr(C)]
pub struct ParticleState {
    /// Stable particle id, unique within a run.
    pub id: u64,
    /// Centre position, metres.
    pub position_m: [f64; 3],
    /// Translational velocity, metres per second.
    pub velocity_m_s: [f64; 3],
    /// Radius, metres.
    pub radius_m: f64,
    /// Momentum the particle received from the fluid during the last coupling interval
    /// (integral of the fluid force over the interval), N s. The fluid removes exactly this from
    /// its momentum balance.
    pub momentum_from_fluid_n_s: [f64; 3],
}

/// The fluid seen by one particle, fluid -> DEM, in the particle order of the matching
/// [`ParticleState`] message.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("cfddem::FluidSample")]
#[repr(C)]
pub struct FluidSample {
    /// Id of the particle this sample belongs to (echoed, so order errors are caught).
    pub id: u64,
    /// Fluid velocity interpolated at the particle centre, metres per second.
    pub fluid_velocity_m_s: [f64; 3],
    /// Fluid volume fraction at the particle centre, dimensionless in (0, 1].
    pub fluid_fraction: f64,
    /// Gradient of the fluid pressure at the particle centre, Pa/m (hydrostatic part excluded:
    /// buoyancy is applied by the DEM from the scene's fluid density).
    pub pressure_gradient_pa_m: [f64; 3],
    /// Linearised drag coefficient K_D, N s/m, so that F_drag = K_D (u - v) (paper eq. 19 with
    /// the particle volume folded in). Lets the DEM re-evaluate drag every substep.
    pub drag_coefficient_n_s_m: f64,
    /// Drag force evaluated by the fluid for the particle velocity it received, N.
    pub drag_force_n: [f64; 3],
}

/// The fluid at a particle's centre, as a fluid engine samples it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FluidAtParticle {
    /// Fluid velocity u, m/s.
    pub velocity_m_s: [f64; 3],
    /// Fluid volume fraction, in (0, 1]; 1 in free fluid.
    pub fluid_fraction: f64,
    /// Pressure gradient without the hydrostatic part, Pa/m.
    pub pressure_gradient_pa_m: [f64; 3],
}

/// The fluid's properties the drag law needs, and the law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Medium {
    pub density_kg_m3: f64,
    pub viscosity_pa_s: f64,
    pub drag_law: crate::drag::DragLaw,
}

impl FluidSample {
    /// The sample a fluid engine sends for particle `p` with the fluid `at` its centre: the
    /// drag coefficient K_D of `medium`'s law at the slip speed |u - v| and the local fluid
    /// fraction, and the drag K_D (u - v) (paper eqs. 19-22). Every fluid engine builds its
    /// samples here, so that all of them evaluate drag the same way, bit for bit.
    pub fn for_particle(p: &ParticleState, at: FluidAtParticle, medium: &Medium) -> FluidSample {
        let u = at.velocity_m_s;
        let slip = [
            u[0] - p.velocity_m_s[0],
            u[1] - p.velocity_m_s[1],
            u[2] - p.velocity_m_s[2],
        ];
        let speed = (slip[0] * slip[0] + slip[1] * slip[1] + slip[2] * slip[2]).sqrt();
        let k = medium.drag_law.coefficient_in(
            2.0 * p.radius_m,
            speed,
            medium.density_kg_m3,
            medium.viscosity_pa_s,
            at.fluid_fraction,
        );
        FluidSample {
            id: p.id,
            fluid_velocity_m_s: u,
            fluid_fraction: at.fluid_fraction,
            pressure_gradient_pa_m: at.pressure_gradient_pa_m,
            drag_coefficient_n_s_m: k,
            drag_force_n: [k * slip[0], k * slip[1], k * slip[2]],
        }
    }
}

/// Kind of a [`ControlMessage`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u32)]
pub enum ControlKind {
    /// Orderly end of the run: the sender has finished its last step.
    Stop = 1,
    /// The sender is giving up; `reason` says why. The receiver exits non-zero.
    Abort = 2,
}

/// Longest abort reason carried, bytes (UTF-8, truncated at a character boundary).
pub const CONTROL_REASON_BYTES: usize = 240;

/// Control message, in either direction: stop or abort with a reason.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("cfddem::ControlMessage")]
#[repr(C)]
pub struct ControlMessage {
    /// [`ControlKind`] as its `u32` value.
    pub kind: u32,
    /// Number of valid bytes in `reason`.
    pub reason_len: u32,
    /// Coupling step at which the message was sent.
    pub step: u64,
    /// UTF-8 reason, `reason_len` bytes valid.
    pub reason: [u8; CONTROL_REASON_BYTES],
}

impl ControlMessage {
    pub fn new(kind: ControlKind, step: u64, reason: &str) -> Self {
        let mut end = reason.len().min(CONTROL_REASON_BYTES);
        while !reason.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0u8; CONTROL_REASON_BYTES];
        bytes[..end].copy_from_slice(&reason.as_bytes()[..end]);
        Self {
            kind: kind as u32,
            reason_len: end as u32,
            step,
            reason: bytes,
        }
    }

    /// The kind, or `None` for a value this version does not know.
    pub fn kind(&self) -> Option<ControlKind> {
        match self.kind {
            1 => Some(ControlKind::Stop),
            2 => Some(ControlKind::Abort),
            _ => None,
        }
    }

    pub fn reason(&self) -> String {
        let len = (self.reason_len as usize).min(CONTROL_REASON_BYTES);
        String::from_utf8_lossy(&self.reason[..len]).into_owned()
    }
}

/// Characters of a peer's or a recording's text (an abort reason) shown in a message.
pub const SHOWN_REASON_CHARS: usize = 1000;

/// A reason that came from outside (a peer, a recording) as it may be shown: one line (a
/// control character, a newline or a terminal escape, is shown escaped, `\n`, `\u{1b}`) of
/// at most [`SHOWN_REASON_CHARS`] characters and then "... (N more bytes)". A recording may
/// hold a reason of any length (one of 300 kB was printed whole, on one line).
pub fn shown_reason(reason: &str) -> String {
    let mut shown = String::with_capacity(reason.len().min(4 * SHOWN_REASON_CHARS));
    let mut count = 0;
    for (at, c) in reason.char_indices() {
        let escaped = c.is_control().then(|| c.escape_default().to_string());
        let width = escaped.as_ref().map_or(1, |e| e.len());
        if count + width > SHOWN_REASON_CHARS {
            shown.push_str(&format!("... ({} more bytes)", reason.len() - at));
            break;
        }
        count += width;
        match escaped {
            Some(e) => shown.push_str(&e),
            None => shown.push(c),
        }
    }
    shown
}

/// A bulk record type that travels as a slice behind a [`StepHeader`]. Gives the recorder and
/// the replayer a uniform, field-by-field view of a record.
pub trait Record:
    Copy + Default + core::fmt::Debug + ZeroCopySend + Serialize + for<'de> Deserialize<'de> + 'static
{
    /// The message this record travels in.
    const MESSAGE: MessageKind;
    /// iceoryx2 service suffix, also in `PROTOCOL.md`.
    const SERVICE: &'static str;

    /// Particle id the record belongs to.
    fn id(&self) -> u64;

    /// Calls `visit(name, value)` for every floating-point field, in layout order.
    fn visit_fields(&self, visit: &mut dyn FnMut(&'static str, f64));
}

/// Which bulk message a record belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MessageKind {
    Particles,
    Fluid,
}

impl core::fmt::Display for MessageKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            MessageKind::Particles => "Particles",
            MessageKind::Fluid => "Fluid",
        })
    }
}

fn visit_vec(visit: &mut dyn FnMut(&'static str, f64), names: [&'static str; 3], v: &[f64; 3]) {
    for (name, value) in names.iter().zip(v) {
        visit(name, *value);
    }
}

impl Record for ParticleState {
    const MESSAGE: MessageKind = MessageKind::Particles;
    const SERVICE: &'static str = "particles";

    fn id(&self) -> u64 {
        self.id
    }

    fn visit_fields(&self, visit: &mut dyn FnMut(&'static str, f64)) {
        visit_vec(
            visit,
            ["position_m[0]", "position_m[1]", "position_m[2]"],
            &self.position_m,
        );
        visit_vec(
            visit,
            ["velocity_m_s[0]", "velocity_m_s[1]", "velocity_m_s[2]"],
            &self.velocity_m_s,
        );
        visit("radius_m", self.radius_m);
        visit_vec(
            visit,
            [
                "momentum_from_fluid_n_s[0]",
                "momentum_from_fluid_n_s[1]",
                "momentum_from_fluid_n_s[2]",
            ],
            &self.momentum_from_fluid_n_s,
        );
    }
}

impl Record for FluidSample {
    const MESSAGE: MessageKind = MessageKind::Fluid;
    const SERVICE: &'static str = "fluid";

    fn id(&self) -> u64 {
        self.id
    }

    fn visit_fields(&self, visit: &mut dyn FnMut(&'static str, f64)) {
        visit_vec(
            visit,
            [
                "fluid_velocity_m_s[0]",
                "fluid_velocity_m_s[1]",
                "fluid_velocity_m_s[2]",
            ],
            &self.fluid_velocity_m_s,
        );
        visit("fluid_fraction", self.fluid_fraction);
        visit_vec(
            visit,
            [
                "pressure_gradient_pa_m[0]",
                "pressure_gradient_pa_m[1]",
                "pressure_gradient_pa_m[2]",
            ],
            &self.pressure_gradient_pa_m,
        );
        visit("drag_coefficient_n_s_m", self.drag_coefficient_n_s_m);
        visit_vec(
            visit,
            ["drag_force_n[0]", "drag_force_n[1]", "drag_force_n[2]"],
            &self.drag_force_n,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, offset_of, size_of};

    /// The byte offsets stated in PROTOCOL.md; an engine in another language relies on them.
    #[test]
    fn layout_matches_protocol_md() {
        assert_eq!(size_of::<StepHeader>(), 16);
        assert_eq!(size_of::<ParticleState>(), 88);
        assert_eq!(offset_of!(ParticleState, position_m), 8);
        assert_eq!(offset_of!(ParticleState, velocity_m_s), 32);
        assert_eq!(offset_of!(ParticleState, radius_m), 56);
        assert_eq!(offset_of!(ParticleState, momentum_from_fluid_n_s), 64);
        assert_eq!(size_of::<FluidSample>(), 96);
        assert_eq!(offset_of!(FluidSample, fluid_velocity_m_s), 8);
        assert_eq!(offset_of!(FluidSample, fluid_fraction), 32);
        assert_eq!(offset_of!(FluidSample, pressure_gradient_pa_m), 40);
        assert_eq!(offset_of!(FluidSample, drag_coefficient_n_s_m), 64);
        assert_eq!(offset_of!(FluidSample, drag_force_n), 72);
        assert_eq!(size_of::<ControlMessage>(), 16 + CONTROL_REASON_BYTES);
        assert_eq!(align_of::<ParticleState>(), 8);
    }

    #[test]
    fn a_shown_reason_is_one_line_of_at_most_a_thousand_characters() {
        assert_eq!(shown_reason("peer gave up"), "peer gave up");
        assert_eq!(shown_reason("a\nb\u{1b}[2J"), "a\\nb\\u{1b}[2J");
        let long = "é".repeat(150_000);
        let shown = shown_reason(&long);
        assert!(shown.starts_with(&"é".repeat(SHOWN_REASON_CHARS)));
        assert!(
            shown.ends_with(&format!(
                "... ({} more bytes)",
                2 * (150_000 - SHOWN_REASON_CHARS)
            )),
            "{}",
            &shown[shown.len() - 40..]
        );
        assert_eq!(shown.lines().count(), 1);
        // Escapes count as what they show: 2 characters per newline.
        let shown = shown_reason(&"y\n".repeat(5000));
        let kept = format!("{}y", "y\\n".repeat(333));
        assert_eq!(kept.chars().count(), SHOWN_REASON_CHARS);
        assert_eq!(shown, format!("{kept}... ({} more bytes)", 10_000 - 667));
    }

    #[test]
    fn abort_reason_is_truncated_on_a_character_boundary() {
        let long = "é".repeat(200); // 400 bytes
        let msg = ControlMessage::new(ControlKind::Abort, 3, &long);
        assert!(msg.reason_len as usize <= CONTROL_REASON_BYTES);
        assert_eq!(msg.reason(), "é".repeat(CONTROL_REASON_BYTES / 2));
        assert_eq!(msg.kind(), Some(ControlKind::Abort));
    }

    #[test]
    fn every_float_field_is_visited_once() {
        let mut n = 0;
        ParticleState::default().visit_fields(&mut |_, _| n += 1);
        assert_eq!(n, 10);
        n = 0;
        FluidSample::default().visit_fields(&mut |_, _| n += 1);
        assert_eq!(n, 11);
    }
}
