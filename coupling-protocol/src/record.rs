//! Recorded exchanges: every message of a run, framed and checksummed, in `exchange.rec`.
//!
//! File layout (all integers little-endian):
//!
//! ```text
//! magic            8 bytes  "CFDDEMRX"
//! format version   u32      RECORDING_FORMAT_VERSION
//! protocol version u32      PROTOCOL_VERSION of the engine that wrote it
//! frames...        each:    payload length u32 | CRC-32 (IEEE) of payload u32 | payload
//! ```
//!
//! A payload is one [`Frame`] encoded with bincode 2.0 (`config::standard()`).

use crate::handshake::{Handshake, Role};
use crate::messages::{
    ControlKind, FluidSample, MessageKind, ParticleState, Record, PROTOCOL_VERSION,
};
use serde::{Deserialize, Serialize};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

pub const RECORDING_MAGIC: &[u8; 8] = b"CFDDEMRX";
pub const RECORDING_FORMAT_VERSION: u32 = 1;
const FILE_HEADER_BYTES: usize = 16;
const FRAME_HEADER_BYTES: usize = 8;
/// Largest frame accepted when reading, bytes: guards against a corrupted length field.
const MAX_FRAME_BYTES: usize = 1 << 31;
/// Most memory one frame may decode into, bytes (about 24 million particle records).
const MAX_DECODED_BYTES: usize = 1 << 31;

/// One recorded message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Frame {
    /// A handshake as announced by the engine of `role`.
    Handshake(Handshake),
    /// A particle-state message, DEM -> fluid.
    Particles {
        step: u64,
        time_s: f64,
        records: Vec<ParticleState>,
    },
    /// A fluid-sample message, fluid -> DEM.
    Fluid {
        step: u64,
        time_s: f64,
        records: Vec<FluidSample>,
    },
    /// A control message sent by `from`.
    Control {
        from: Role,
        kind: ControlKind,
        step: u64,
        reason: String,
    },
}

impl Frame {
    /// The engine that sent this frame.
    pub fn sender(&self) -> Option<Role> {
        match self {
            Frame::Handshake(h) => Role::from_u32(h.role),
            Frame::Particles { .. } => Some(Role::Dem),
            Frame::Fluid { .. } => Some(Role::Fluid),
            Frame::Control { from, .. } => Some(*from),
        }
    }

    /// Short one-line description: kind, step, time, size.
    pub fn summary(&self) -> String {
        match self {
            Frame::Handshake(h) => format!(
                "Handshake {} case {:016x} dt_fluid {} dt_dem {} substeps {} end {} capacity {}",
                h.describe(),
                h.case_hash,
                h.dt_fluid_s,
                h.dt_dem_s,
                h.substeps,
                h.end_time_s,
                h.particle_capacity
            ),
            Frame::Particles {
                step,
                time_s,
                records,
            } => {
                format!(
                    "Particles step {step} t {time_s:e} s, {} particles",
                    records.len()
                )
            }
            Frame::Fluid {
                step,
                time_s,
                records,
            } => {
                format!(
                    "Fluid step {step} t {time_s:e} s, {} samples",
                    records.len()
                )
            }
            Frame::Control {
                from,
                kind,
                step,
                reason,
            } => {
                format!(
                    "Control {kind:?} from {from} at step {step} {}",
                    crate::messages::shown_reason(reason)
                )
            }
        }
    }
}

/// Builds a [`Frame`] from a bulk message and gives its records back.
pub trait FramedRecord: Record {
    fn frame(step: u64, time_s: f64, records: Vec<Self>) -> Frame;
    /// `(step, time, records)` if `frame` is a message of this record type.
    fn unframe(frame: &Frame) -> Option<(u64, f64, &[Self])>;
}

impl FramedRecord for ParticleState {
    fn frame(step: u64, time_s: f64, records: Vec<Self>) -> Frame {
        Frame::Particles {
            step,
            time_s,
            records,
        }
    }
    fn unframe(frame: &Frame) -> Option<(u64, f64, &[Self])> {
        match frame {
            Frame::Particles {
                step,
                time_s,
                records,
            } => Some((*step, *time_s, records)),
            _ => None,
        }
    }
}

impl FramedRecord for FluidSample {
    fn frame(step: u64, time_s: f64, records: Vec<Self>) -> Frame {
        Frame::Fluid {
            step,
            time_s,
            records,
        }
    }
    fn unframe(frame: &Frame) -> Option<(u64, f64, &[Self])> {
        match frame {
            Frame::Fluid {
                step,
                time_s,
                records,
            } => Some((*step, *time_s, records)),
            _ => None,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not an exchange recording (bad magic at byte offset 0)")]
    BadMagic { path: PathBuf },
    #[error("{path}: recording format {found} is not supported (this build reads {RECORDING_FORMAT_VERSION})")]
    UnsupportedVersion { path: PathBuf, found: u32 },
    #[error("{path}: truncated at byte offset {offset}: {what} needs {needed} bytes, {available} remain")]
    Truncated {
        path: PathBuf,
        offset: usize,
        what: String,
        needed: usize,
        available: usize,
    },
    #[error("{path}: checksum mismatch in frame {index} at byte offset {offset} (stored {stored:08x}, computed {computed:08x}): the file is corrupted")]
    Checksum {
        path: PathBuf,
        index: usize,
        offset: usize,
        stored: u32,
        computed: u32,
    },
    #[error("{path}: frame {index} at byte offset {offset} does not decode: {message}")]
    Decode {
        path: PathBuf,
        index: usize,
        offset: usize,
        message: String,
    },
}

/// Appends frames to a recording file.
pub struct ExchangeRecorder {
    path: PathBuf,
    out: BufWriter<std::fs::File>,
}

impl ExchangeRecorder {
    pub fn create(path: &Path) -> Result<Self, RecordingError> {
        let io = |source| RecordingError::Io {
            path: path.to_owned(),
            source,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut out = BufWriter::with_capacity(1 << 20, file);
        out.write_all(RECORDING_MAGIC).map_err(io)?;
        out.write_all(&RECORDING_FORMAT_VERSION.to_le_bytes())
            .map_err(io)?;
        out.write_all(&PROTOCOL_VERSION.to_le_bytes()).map_err(io)?;
        Ok(Self {
            path: path.to_owned(),
            out,
        })
    }

    pub fn write(&mut self, frame: &Frame) -> Result<(), RecordingError> {
        let payload = bincode::serde::encode_to_vec(frame, bincode::config::standard())
            .expect("frames always encode");
        let io = |source| RecordingError::Io {
            path: self.path.clone(),
            source,
        };
        self.out
            .write_all(&(payload.len() as u32).to_le_bytes())
            .map_err(io)?;
        self.out
            .write_all(&crc32fast::hash(&payload).to_le_bytes())
            .map_err(io)?;
        self.out.write_all(&payload).map_err(io)
    }

    /// Flushes buffered frames to the file.
    pub fn finish(mut self) -> Result<(), RecordingError> {
        let path = self.path.clone();
        self.out
            .flush()
            .map_err(|source| RecordingError::Io { path, source })
    }
}

/// A recording read whole into memory, with the byte offset of each frame.
#[derive(Debug, Clone)]
pub struct Recording {
    pub path: PathBuf,
    pub protocol_version: u32,
    pub frames: Vec<Frame>,
    pub offsets: Vec<usize>,
}

impl Recording {
    pub fn read(path: &Path) -> Result<Recording, RecordingError> {
        let bytes = std::fs::read(path).map_err(|source| RecordingError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&bytes, path)
    }

    pub fn parse(bytes: &[u8], path: &Path) -> Result<Recording, RecordingError> {
        let truncated = |offset: usize, what: &str, needed: usize| RecordingError::Truncated {
            path: path.to_owned(),
            offset,
            what: what.to_owned(),
            needed,
            available: bytes.len().saturating_sub(offset),
        };
        if bytes.len() < FILE_HEADER_BYTES && (bytes.len() < 8 || &bytes[..8] == RECORDING_MAGIC) {
            return Err(truncated(0, "the file header", FILE_HEADER_BYTES));
        }
        if &bytes[..8] != RECORDING_MAGIC {
            return Err(RecordingError::BadMagic {
                path: path.to_owned(),
            });
        }
        let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        let version = u32_at(8);
        if version != RECORDING_FORMAT_VERSION {
            return Err(RecordingError::UnsupportedVersion {
                path: path.to_owned(),
                found: version,
            });
        }
        let protocol_version = u32_at(12);
        let mut frames = Vec::new();
        let mut offsets = Vec::new();
        let mut offset = FILE_HEADER_BYTES;
        while offset < bytes.len() {
            let index = frames.len();
            if bytes.len() - offset < FRAME_HEADER_BYTES {
                return Err(truncated(
                    offset,
                    &format!("the header of frame {index}"),
                    FRAME_HEADER_BYTES,
                ));
            }
            let len = u32_at(offset) as usize;
            let stored = u32_at(offset + 4);
            let start = offset + FRAME_HEADER_BYTES;
            if len > MAX_FRAME_BYTES || bytes.len() - start < len {
                return Err(truncated(
                    start,
                    &format!("the payload of frame {index}"),
                    len,
                ));
            }
            let payload = &bytes[start..start + len];
            let computed = crc32fast::hash(payload);
            if computed != stored {
                return Err(RecordingError::Checksum {
                    path: path.to_owned(),
                    index,
                    offset,
                    stored,
                    computed,
                });
            }
            // The limit bounds what a length inside the payload may claim before anything is
            // allocated: a damaged length (2^62 bytes of abort reason) is an error, not an abort.
            let config = bincode::config::standard().with_limit::<MAX_DECODED_BYTES>();
            let (frame, used) = bincode::serde::decode_from_slice::<Frame, _>(payload, config)
                .map_err(|e| RecordingError::Decode {
                    path: path.to_owned(),
                    index,
                    offset,
                    message: e.to_string(),
                })?;
            if used != len {
                return Err(RecordingError::Decode {
                    path: path.to_owned(),
                    index,
                    offset,
                    message: format!("{} trailing bytes", len - used),
                });
            }
            frames.push(frame);
            offsets.push(offset);
            offset = start + len;
        }
        Ok(Recording {
            path: path.to_owned(),
            protocol_version,
            frames,
            offsets,
        })
    }

    /// The handshake recorded for `role`.
    pub fn handshake(&self, role: Role) -> Option<&Handshake> {
        self.frames.iter().find_map(|f| match f {
            Frame::Handshake(h) if h.role == role as u32 => Some(h),
            _ => None,
        })
    }
}

/// How two floating-point values must agree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tolerance {
    /// Same bits (so -0.0 differs from 0.0, and NaN equals the same NaN).
    Bitwise,
    /// |a - b| <= rel * max(|a|, |b|).
    Relative(f64),
}

impl Tolerance {
    pub fn agrees(self, a: f64, b: f64) -> bool {
        match self {
            Tolerance::Bitwise => a.to_bits() == b.to_bits(),
            Tolerance::Relative(rel) => a == b || (a - b).abs() <= rel * a.abs().max(b.abs()),
        }
    }
}

/// The first place where two messages (or recordings) differ.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    pub frame: usize,
    pub message: String,
    pub step: Option<u64>,
    pub particle_id: Option<u64>,
    pub field: String,
    pub expected: String,
    pub found: String,
}

impl core::fmt::Display for Divergence {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "frame {}: {}", self.frame, self.message)?;
        if let Some(step) = self.step {
            write!(f, " step {step}")?;
        }
        if let Some(id) = self.particle_id {
            write!(f, " particle id {id}")?;
        }
        write!(
            f,
            " field {}: {} vs {}",
            self.field, self.expected, self.found
        )
    }
}

/// Compares two bulk messages record by record, field by field.
pub fn compare_records<R: Record>(
    frame: usize,
    step: u64,
    expected: &[R],
    found: &[R],
    tolerance: Tolerance,
) -> Option<Divergence> {
    let at = |particle_id: Option<u64>, field: &str, e: String, f: String| Divergence {
        frame,
        message: R::MESSAGE.to_string(),
        step: Some(step),
        particle_id,
        field: field.to_owned(),
        expected: e,
        found: f,
    };
    if expected.len() != found.len() {
        return Some(at(
            None,
            "count",
            expected.len().to_string(),
            found.len().to_string(),
        ));
    }
    for (e, f) in expected.iter().zip(found) {
        if e.id() != f.id() {
            return Some(at(
                Some(e.id()),
                "id",
                e.id().to_string(),
                f.id().to_string(),
            ));
        }
        let mut values = Vec::with_capacity(12);
        f.visit_fields(&mut |_, v| values.push(v));
        let mut index = 0;
        let mut first = None;
        e.visit_fields(&mut |name, v| {
            if first.is_none() && !tolerance.agrees(v, values[index]) {
                first = Some(at(
                    Some(e.id()),
                    name,
                    format!("{v:e}"),
                    format!("{:e}", values[index]),
                ));
            }
            index += 1;
        });
        if first.is_some() {
            return first;
        }
    }
    None
}

fn frame_kind(frame: &Frame) -> &'static str {
    match frame {
        Frame::Handshake(_) => "Handshake",
        Frame::Particles { .. } => "Particles",
        Frame::Fluid { .. } => "Fluid",
        Frame::Control { .. } => "Control",
    }
}

/// Compares two frames; `None` when they agree within `tolerance`.
pub fn compare_frames(
    index: usize,
    a: &Frame,
    b: &Frame,
    tolerance: Tolerance,
) -> Option<Divergence> {
    let whole = |field: &str, e: String, f: String| Divergence {
        frame: index,
        message: frame_kind(a).to_owned(),
        step: None,
        particle_id: None,
        field: field.to_owned(),
        expected: e,
        found: f,
    };
    match (a, b) {
        (
            Frame::Particles {
                step: s1,
                time_s: t1,
                records: r1,
            },
            Frame::Particles {
                step: s2,
                time_s: t2,
                records: r2,
            },
        ) => {
            if s1 != s2 {
                return Some(whole("step", s1.to_string(), s2.to_string()));
            }
            if !tolerance.agrees(*t1, *t2) {
                return Some(whole("time_s", format!("{t1:e}"), format!("{t2:e}")));
            }
            compare_records(index, *s1, r1, r2, tolerance)
        }
        (
            Frame::Fluid {
                step: s1,
                time_s: t1,
                records: r1,
            },
            Frame::Fluid {
                step: s2,
                time_s: t2,
                records: r2,
            },
        ) => {
            if s1 != s2 {
                return Some(whole("step", s1.to_string(), s2.to_string()));
            }
            if !tolerance.agrees(*t1, *t2) {
                return Some(whole("time_s", format!("{t1:e}"), format!("{t2:e}")));
            }
            compare_records(index, *s1, r1, r2, tolerance)
        }
        _ if frame_kind(a) != frame_kind(b) => Some(whole(
            "kind",
            frame_kind(a).to_owned(),
            frame_kind(b).to_owned(),
        )),
        _ if a != b => Some(whole("content", a.summary(), b.summary())),
        _ => None,
    }
}

/// First divergence between two recordings.
pub fn diff_recordings(a: &Recording, b: &Recording, tolerance: Tolerance) -> Option<Divergence> {
    for (i, (fa, fb)) in a.frames.iter().zip(&b.frames).enumerate() {
        if let Some(d) = compare_frames(i, fa, fb, tolerance) {
            return Some(d);
        }
    }
    if a.frames.len() != b.frames.len() {
        let i = a.frames.len().min(b.frames.len());
        let describe = |r: &Recording| {
            r.frames
                .get(i)
                .map_or("end of recording".to_owned(), Frame::summary)
        };
        return Some(Divergence {
            frame: i,
            message: "frame count".to_owned(),
            step: None,
            particle_id: None,
            field: format!("{} vs {} frames", a.frames.len(), b.frames.len()),
            expected: describe(a),
            found: describe(b),
        });
    }
    None
}

/// Which message kind a recorded frame is, for replay bookkeeping.
pub fn message_kind(frame: &Frame) -> Option<MessageKind> {
    match frame {
        Frame::Particles { .. } => Some(MessageKind::Particles),
        Frame::Fluid { .. } => Some(MessageKind::Fluid),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_frames() -> Vec<Frame> {
        let p = ParticleState {
            id: 7,
            radius_m: 1e-5,
            position_m: [1.0, 2.0, 3.0],
            ..Default::default()
        };
        vec![
            Frame::Particles {
                step: 0,
                time_s: 0.0,
                records: vec![p, ParticleState { id: 8, ..p }],
            },
            Frame::Fluid {
                step: 1,
                time_s: 1e-5,
                records: vec![FluidSample {
                    id: 7,
                    fluid_fraction: 1.0,
                    ..Default::default()
                }],
            },
            Frame::Control {
                from: Role::Fluid,
                kind: ControlKind::Stop,
                step: 1,
                reason: String::new(),
            },
        ]
    }

    fn write(path: &Path) {
        let mut rec = ExchangeRecorder::create(path).unwrap();
        for f in sample_frames() {
            rec.write(&f).unwrap();
        }
        rec.finish().unwrap();
    }

    fn temp(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("cfddem-record-test-{}-{name}", std::process::id()))
    }

    /// A frame with a valid checksum whose abort reason claims 2^62 (or 2^40) bytes: every
    /// reader refuses it with a one-line error instead of aborting on the allocation.
    #[test]
    fn a_length_inside_a_frame_is_bounded_before_anything_is_allocated() {
        for claimed in [1u64 << 62, 1u64 << 40] {
            let path = temp(&format!("claim-{claimed}"));
            let mut rec = ExchangeRecorder::create(&path).unwrap();
            rec.write(&Frame::Control {
                from: Role::Fluid,
                kind: ControlKind::Abort,
                step: 0,
                reason: String::new(),
            })
            .unwrap();
            rec.finish().unwrap();
            let mut bytes = std::fs::read(&path).unwrap();
            // The empty reason's length is the payload's last byte, 0; bincode's varint for a
            // u64 is 253 followed by its 8 bytes.
            assert_eq!(bytes.pop(), Some(0));
            bytes.push(253);
            bytes.extend_from_slice(&claimed.to_le_bytes());
            let payload = bytes[FILE_HEADER_BYTES + FRAME_HEADER_BYTES..].to_vec();
            let header = FILE_HEADER_BYTES;
            bytes[header..header + 4].copy_from_slice(&(payload.len() as u32).to_le_bytes());
            bytes[header + 4..header + 8].copy_from_slice(&crc32fast::hash(&payload).to_le_bytes());
            std::fs::write(&path, &bytes).unwrap();
            let e = Recording::read(&path).unwrap_err();
            assert!(
                matches!(e, RecordingError::Decode { index: 0, .. }),
                "{claimed}: {e}"
            );
            assert!(!e.to_string().contains('\n'), "{e}");
            std::fs::remove_file(&path).unwrap();
        }
    }

    #[test]
    fn frames_round_trip_with_offsets() {
        let path = temp("roundtrip");
        write(&path);
        let rec = Recording::read(&path).unwrap();
        assert_eq!(rec.frames, sample_frames());
        assert_eq!(rec.offsets[0], FILE_HEADER_BYTES);
        assert!(diff_recordings(&rec, &rec, Tolerance::Bitwise).is_none());
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn truncation_names_the_offset() {
        let path = temp("trunc");
        write(&path);
        let bytes = std::fs::read(&path).unwrap();
        let rec = Recording::parse(&bytes, &path).unwrap();
        let cut = rec.offsets[2] + 3; // inside the third frame's header
        let msg = Recording::parse(&bytes[..cut], &path)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains(&format!("truncated at byte offset {}", rec.offsets[2])),
            "{msg}"
        );
        let cut = rec.offsets[1] + FRAME_HEADER_BYTES + 2; // inside the second frame's payload
        let msg = Recording::parse(&bytes[..cut], &path)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains(&format!("offset {}", rec.offsets[1] + FRAME_HEADER_BYTES)),
            "{msg}"
        );
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn a_flipped_bit_is_a_checksum_error_at_its_frame() {
        let path = temp("flip");
        write(&path);
        let mut bytes = std::fs::read(&path).unwrap();
        let rec = Recording::parse(&bytes, &path).unwrap();
        bytes[rec.offsets[1] + FRAME_HEADER_BYTES + 5] ^= 0x10;
        let msg = Recording::parse(&bytes, &path).unwrap_err().to_string();
        assert!(
            msg.contains(&format!("frame 1 at byte offset {}", rec.offsets[1])),
            "{msg}"
        );
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn not_a_recording_is_refused() {
        let msg = Recording::parse(b"hello world, this is text", Path::new("x.rec"))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("bad magic"), "{msg}");
    }

    #[test]
    fn divergence_names_step_particle_and_field() {
        let a = Recording {
            path: "a".into(),
            protocol_version: 1,
            frames: sample_frames(),
            offsets: vec![],
        };
        let mut b = a.clone();
        if let Frame::Particles { records, .. } = &mut b.frames[0] {
            records[1].velocity_m_s[2] = -1e-3;
        }
        let d = diff_recordings(&a, &b, Tolerance::Bitwise).unwrap();
        assert_eq!((d.frame, d.step, d.particle_id), (0, Some(0), Some(8)));
        assert_eq!(d.field, "velocity_m_s[2]");
        assert_eq!(d.found, "-1e-3");
        assert!(diff_recordings(&a, &b, Tolerance::Relative(0.5)).is_some());
    }

    #[test]
    fn relative_tolerance_accepts_small_differences_only() {
        assert!(Tolerance::Relative(1e-9).agrees(1.0, 1.0 + 1e-12));
        assert!(!Tolerance::Relative(1e-9).agrees(1.0, 1.0 + 1e-6));
        assert!(!Tolerance::Bitwise.agrees(1.0, 1.0 + f64::EPSILON));
    }
}
