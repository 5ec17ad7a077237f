//! The handshake both engines exchange before step 0, and the refusal when they disagree.

use crate::messages::PROTOCOL_VERSION;
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Which side of the coupling an engine plays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u32)]
pub enum Role {
    /// The fluid engine: time master, answers particle states with fluid samples.
    Fluid = 1,
    /// The DEM engine: sends particle states, runs substeps with the fluid's forces.
    Dem = 2,
}

impl Role {
    pub fn peer(self) -> Role {
        match self {
            Role::Fluid => Role::Dem,
            Role::Dem => Role::Fluid,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Role::Fluid => "fluid",
            Role::Dem => "dem",
        }
    }

    pub fn from_u32(v: u32) -> Option<Role> {
        match v {
            1 => Some(Role::Fluid),
            2 => Some(Role::Dem),
            _ => None,
        }
    }
}

impl core::fmt::Display for Role {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What each engine announces about itself before step 0. Fixed layout (`PROTOCOL.md`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("cfddem::Handshake")]
#[repr(C)]
pub struct Handshake {
    pub protocol_version: u32,
    /// [`Role`] as its `u32` value.
    pub role: u32,
    /// Hash of the scene this engine parsed (the scene crate's `Scene::hash`).
    pub case_hash: u64,
    /// Coupling (fluid) step, seconds.
    pub dt_fluid_s: f64,
    /// DEM step, seconds.
    pub dt_dem_s: f64,
    /// DEM steps per coupling step.
    pub substeps: u64,
    /// Simulated end time, seconds.
    pub end_time_s: f64,
    /// Most particles in one message.
    pub particle_capacity: u64,
    /// Engine name, UTF-8, zero padded.
    pub engine_name: [u8; 32],
    /// Engine version, UTF-8, zero padded.
    pub engine_version: [u8; 16],
}

/// A float in at most 10 significant digits, trailing zeros dropped: `5e-6`, not
/// `0.0000049999999999999996`.
pub fn short(x: f64) -> String {
    let s = format!("{x:.9e}");
    match s.split_once('e') {
        Some((mantissa, exp)) if mantissa.contains('.') => {
            format!(
                "{}e{exp}",
                mantissa.trim_end_matches('0').trim_end_matches('.')
            )
        }
        _ => s,
    }
}

fn padded<const N: usize>(s: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut end = s.len().min(N);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&s.as_bytes()[..end]);
    out
}

fn unpadded(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// What both peers must agree on about the case, as the scene file gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaseTerms {
    pub case_hash: u64,
    pub dt_fluid_s: f64,
    pub dt_dem_s: f64,
    pub substeps: u64,
    pub end_time_s: f64,
    pub particle_capacity: u64,
}

impl Handshake {
    /// The handshake of an engine playing `role` on the case `terms`.
    pub fn new(role: Role, terms: &CaseTerms, engine_name: &str, engine_version: &str) -> Self {
        Handshake {
            protocol_version: PROTOCOL_VERSION,
            role: role as u32,
            case_hash: terms.case_hash,
            dt_fluid_s: terms.dt_fluid_s,
            dt_dem_s: terms.dt_dem_s,
            substeps: terms.substeps,
            end_time_s: terms.end_time_s,
            particle_capacity: terms.particle_capacity,
            engine_name: padded(engine_name),
            engine_version: padded(engine_version),
        }
    }

    pub fn engine_name(&self) -> String {
        unpadded(&self.engine_name)
    }

    pub fn engine_version(&self) -> String {
        unpadded(&self.engine_version)
    }

    /// "dem-solver 0.1.0 (dem)": how messages name an engine.
    pub fn describe(&self) -> String {
        let role = Role::from_u32(self.role).map_or("unknown role", Role::as_str);
        format!("{} {} ({role})", self.engine_name(), self.engine_version())
    }

    /// Compares this engine's handshake with its peer's. Both sides run the same check on the
    /// same pair, so both refuse together and print the same reasons.
    pub fn check_peer(&self, peer: &Handshake) -> Result<(), HandshakeRefusal> {
        let me = self.describe();
        let them = peer.describe();
        let mut mismatches = self.differences(&me, peer, &them);
        let expected_peer_role = Role::from_u32(self.role).map(Role::peer).map(|r| r as u32);
        if expected_peer_role != Some(peer.role) {
            mismatches.push(format!(
                "role: {me} expects a peer of the other role, {them} is not"
            ));
        }
        for h in [self, peer] {
            let implied = h.substeps as f64 * h.dt_dem_s;
            if (implied - h.dt_fluid_s).abs() > 1e-9 * h.dt_fluid_s {
                mismatches.push(format!(
                    "time steps of {}: dt_fluid_s = {} but substeps * dt_dem_s = {} * {} = {}",
                    h.describe(),
                    h.dt_fluid_s,
                    h.substeps,
                    h.dt_dem_s,
                    short(implied)
                ));
            }
        }
        if mismatches.is_empty() {
            Ok(())
        } else {
            Err(HandshakeRefusal { mismatches })
        }
    }

    /// Every run parameter on which `self` (called `me`) and `other` (called `them`) differ,
    /// each with both values. Engine names and roles are not compared.
    pub fn differences(&self, me: &str, other: &Handshake, them: &str) -> Vec<String> {
        let mut out = Vec::new();
        let mut differ = |what: &str, mine: String, theirs: String| {
            if mine != theirs {
                out.push(format!("{what}: {me} has {mine}, {them} has {theirs}"));
            }
        };
        differ(
            "protocol version",
            self.protocol_version.to_string(),
            other.protocol_version.to_string(),
        );
        differ(
            "case hash",
            format!("{:016x}", self.case_hash),
            format!("{:016x}", other.case_hash),
        );
        differ(
            "dt_fluid_s",
            self.dt_fluid_s.to_string(),
            other.dt_fluid_s.to_string(),
        );
        differ(
            "dt_dem_s",
            self.dt_dem_s.to_string(),
            other.dt_dem_s.to_string(),
        );
        differ(
            "substeps",
            self.substeps.to_string(),
            other.substeps.to_string(),
        );
        differ(
            "end_time_s",
            self.end_time_s.to_string(),
            other.end_time_s.to_string(),
        );
        differ(
            "particle capacity",
            self.particle_capacity.to_string(),
            other.particle_capacity.to_string(),
        );
        out
    }
}

/// The peers disagree; every disagreement is listed with both values.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("handshake refused: {}", mismatches.join("; "))]
pub struct HandshakeRefusal {
    pub mismatches: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A case of 1e-4 s at dt_fluid 1e-5 s = 100 x dt_dem 1e-7 s.
    fn terms() -> CaseTerms {
        CaseTerms {
            case_hash: 0x1234_5678_9abc_def0,
            dt_fluid_s: 1e-5,
            dt_dem_s: 1e-7,
            substeps: 100,
            end_time_s: 1e-4,
            particle_capacity: 4,
        }
    }

    fn pair() -> (Handshake, Handshake) {
        let s = terms();
        (
            Handshake::new(Role::Fluid, &s, "fluid-solver", "0.1.0"),
            Handshake::new(Role::Dem, &s, "dem-solver", "0.1.0"),
        )
    }

    fn refusal(fluid: &Handshake, dem: &Handshake) -> String {
        let a = fluid.check_peer(dem).unwrap_err().to_string();
        let b = dem.check_peer(fluid).unwrap_err();
        assert_eq!(
            b.mismatches.len(),
            fluid.check_peer(dem).unwrap_err().mismatches.len()
        );
        a
    }

    #[test]
    fn matching_peers_are_accepted_both_ways() {
        let (f, d) = pair();
        assert_eq!(f.check_peer(&d), Ok(()));
        assert_eq!(d.check_peer(&f), Ok(()));
    }

    #[test]
    fn protocol_version_mismatch_names_both_versions() {
        let (f, mut d) = pair();
        d.protocol_version = 7;
        let msg = refusal(&f, &d);
        assert!(
            msg.contains(
                "protocol version: fluid-solver 0.1.0 (fluid) has 1, dem-solver 0.1.0 (dem) has 7"
            ),
            "{msg}"
        );
    }

    #[test]
    fn case_hash_mismatch_names_both_hashes() {
        let (f, mut d) = pair();
        d.case_hash = 0xabc;
        let msg = refusal(&f, &d);
        assert!(
            msg.contains(&format!(
                "case hash: fluid-solver 0.1.0 (fluid) has {:016x}",
                f.case_hash
            )),
            "{msg}"
        );
        assert!(
            msg.contains("dem-solver 0.1.0 (dem) has 0000000000000abc"),
            "{msg}"
        );
    }

    #[test]
    fn inconsistent_substeps_are_refused_with_the_product() {
        let (f, mut d) = pair();
        d.substeps = 50;
        let msg = refusal(&f, &d);
        assert!(
            msg.contains(
                "substeps: fluid-solver 0.1.0 (fluid) has 100, dem-solver 0.1.0 (dem) has 50"
            ),
            "{msg}"
        );
        assert!(
            msg.contains("dt_fluid_s = 0.00001 but substeps * dt_dem_s = 50 * 0.0000001 = 5e-6"),
            "{msg}"
        );
    }

    #[test]
    fn two_engines_of_one_role_are_refused() {
        let (f, _) = pair();
        let msg = refusal(&f, &f.clone());
        assert!(msg.contains("role:"), "{msg}");
    }

    #[test]
    fn capacity_and_end_time_mismatches_are_listed_together() {
        let (f, mut d) = pair();
        d.particle_capacity = 9;
        d.end_time_s = 2.0;
        let r = f.check_peer(&d).unwrap_err();
        assert_eq!(r.mismatches.len(), 2, "{r}");
    }
}
