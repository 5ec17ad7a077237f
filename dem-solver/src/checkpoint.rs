//! The DEM engine's checkpoint: what `--resume` needs to continue a run bit for bit, in the
//! container of [`engine_kit::checkpoint`] (written at the top of coupling step n,
//! before `Particles(n)` is sent): the simulation's [`DemState`] as it is, and where the
//! outputs stood.

use crate::output::OutputMarks;
use crate::simulation::state::DemState;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};

/// Shape of the DEM payload, its first field: bumped whenever [`DemState`] or
/// [`DemCheckpoint`] changes shape, so that a file of another shape is refused by name
/// instead of failing somewhere inside the decode. (Payloads before this field began with the
/// particle count; the value is chosen far beyond any count, "DEM" and the shape's number in
/// its bytes: 4 since each particle carries its material.)
pub const DEM_CHECKPOINT_FORMAT: u32 = 0x4445_4d04;

/// The DEM's state at the top of a coupling step, and where its outputs stood.
#[derive(Debug, Clone, Serialize)]
pub struct DemCheckpoint {
    /// [`DEM_CHECKPOINT_FORMAT`] of the engine that wrote it.
    pub format: u32,
    pub state: DemState,
    pub output: OutputMarks,
}

impl DemCheckpoint {
    pub fn new(state: DemState, output: OutputMarks) -> Self {
        Self {
            format: DEM_CHECKPOINT_FORMAT,
            state,
            output,
        }
    }
}

impl<'de> Deserialize<'de> for DemCheckpoint {
    /// Reads the format first and refuses any other before decoding the state.
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Fields;
        impl<'de> Visitor<'de> for Fields {
            type Value = DemCheckpoint;

            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a DEM checkpoint (format, state, output marks)")
            }

            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<DemCheckpoint, A::Error> {
                let format: u32 = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(0, &self))?;
                if format != DEM_CHECKPOINT_FORMAT {
                    return Err(de::Error::custom(format!(
                        "DEM payload format {format:#x}, this dem-solver reads \
                         {DEM_CHECKPOINT_FORMAT:#x} (the file is from another version): \
                         start the run again without --resume"
                    )));
                }
                let state = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(1, &self))?;
                let output = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(2, &self))?;
                Ok(DemCheckpoint {
                    format,
                    state,
                    output,
                })
            }
        }
        d.deserialize_struct("DemCheckpoint", &["format", "state", "output"], Fields)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DemSimulation;
    use bincode::config::standard;

    fn checkpoint() -> DemCheckpoint {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/golden/two-way-short.toml"
        );
        let scene = cfddem_scene::Scene::load(std::path::Path::new(path)).unwrap();
        let sim = DemSimulation::from_scene(&scene).unwrap();
        let marks = OutputMarks {
            timeseries_len: 10,
            particles_len: 20,
            snapshots: vec![(0.0, "particles_000000.vtp".into())],
            last_row: None,
        };
        DemCheckpoint::new(sim.checkpoint().clone(), marks)
    }

    #[test]
    fn a_checkpoint_round_trips() {
        let bytes = bincode::serde::encode_to_vec(checkpoint(), standard()).unwrap();
        let (back, _): (DemCheckpoint, _) =
            bincode::serde::decode_from_slice(&bytes, standard()).unwrap();
        assert_eq!(
            bincode::serde::encode_to_vec(back, standard()).unwrap(),
            bytes
        );
    }

    /// Regression: a payload of another layout failed somewhere inside the state's decode, or
    /// worse, decoded. It is now refused at its first field, naming the format.
    #[test]
    fn a_payload_of_another_format_is_refused_by_name() {
        let mut old = checkpoint();
        old.format = DEM_CHECKPOINT_FORMAT - 1;
        let bytes = bincode::serde::encode_to_vec(old, standard()).unwrap();
        let err = bincode::serde::decode_from_slice::<DemCheckpoint, _>(&bytes, standard())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("DEM payload format 0x44454d03") && err.contains("without --resume"),
            "{err}"
        );
        // A payload from before the format field (it began with the particle count) too.
        let bytes = bincode::serde::encode_to_vec((7u64, 0u8), standard()).unwrap();
        let err = bincode::serde::decode_from_slice::<DemCheckpoint, _>(&bytes, standard())
            .unwrap_err()
            .to_string();
        assert!(err.contains("DEM payload format 0x7,"), "{err}");
    }
}
