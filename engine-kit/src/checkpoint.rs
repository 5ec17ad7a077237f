//! Checkpoint files: the container both engines write their state into, so that `--resume`
//! continues a stopped or killed run to the same bits as an uninterrupted one.
//!
//! Both engines checkpoint at the same coupling step n, at the top of step n: the DEM before it
//! sends `Particles(n)`, the fluid before it receives it (PROTOCOL.md 6.2). No message is in
//! flight then, and each side's state is a function of steps 0..n only. Each engine writes
//! `OUT/checkpoint/<role>.<step>.ckpt` atomically (a temporary file, fsync, rename, fsync of the
//! folder), so a kill leaves either the whole file or none.
//!
//! A step can be resumed from only when *both* engines' files of that step are there and valid
//! (a "complete pair"). An engine deletes its older files only once it knows the pair of the new
//! step is complete: after the first receive of step n, which the peer sends only after its own
//! checkpoint of step n is on disk. So at any moment the newest complete pair exists, and the
//! reader ([`latest_pair`]) takes the newest step whose two files both pass the checks, falling
//! back to an older one when the newest is incomplete or damaged. No message of the protocol
//! changes.
//!
//! A dry scene's run has the DEM engine alone ([`crate::drive::drive_alone`]): its checkpoint of
//! a step is complete by itself, and the readers are told so (`alone`).
//!
//! File layout (little-endian):
//!
//! | offset | size | field |
//! | --- | --- | --- |
//! | 0 | 8 | magic, ASCII `CFDDEMCK` |
//! | 8 | 4 | format version, u32, [`CHECKPOINT_FORMAT_VERSION`] |
//! | 12 | 4 | role, u32 (1 fluid, 2 dem, as in the handshake) |
//! | 16 | 8 | scene hash without the end time, u64 ([`resume_hash`]) |
//! | 24 | 8 | step n, u64 |
//! | 32 | 8 | time t_n, f64, s |
//! | 40 | 8 | payload length L, u64 |
//! | 48 | 4 | CRC-32 of bytes 0..48 followed by the payload |
//! | 52 | L | payload: the engine's state, bincode 2 `config::standard()` through serde |
//!
//! The payload is private to each engine (its own state types); only the engine that wrote a
//! file reads its payload.
//!
//! A checkpoint belongs to a scene, not to an end time: the hash in its header leaves the end
//! time out ([`resume_hash`]), so that `--resume` with a later end time (`--end-time`, the
//! runner's `--duration`, or an edited `run.end_time_s`) extends a finished run. The resumed
//! run's end must lie after the checkpoint ([`check_end_time`]). Everything else of the scene
//! must be the same: the engines' state and the outputs up to the checkpoint do not depend on
//! the end time, so the extended run is bit for bit a run of the longer duration from the start
//! (test `a_finished_run_resumed_with_a_longer_duration_ends_as_one_long_run`, tests/tests/resume.rs).

use coupling_protocol::Role;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Folder of the checkpoints inside a run's output folder.
pub const CHECKPOINT_DIR: &str = "checkpoint";
pub const CHECKPOINT_MAGIC: &[u8; 8] = b"CFDDEMCK";
/// Bumped whenever the header or an engine's payload changes shape (3: the header's hash
/// leaves the end time out).
pub const CHECKPOINT_FORMAT_VERSION: u32 = 3;
const HEADER_LEN: usize = 52;

/// What a checkpoint says about itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckpointHeader {
    pub role: Role,
    /// [`resume_hash`] of the scene of the run that wrote it.
    pub case_hash: u64,
    /// The coupling step n the state belongs to (the top of step n).
    pub step: u64,
    /// t_n = n dt_fluid_s, s.
    pub time_s: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a checkpoint file (no CFDDEMCK magic at byte 0)")]
    NotACheckpoint { path: PathBuf },
    #[error("{path}: checkpoint format version {found}, this engine reads version {CHECKPOINT_FORMAT_VERSION}")]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: truncated checkpoint: the {what} needs bytes up to {needed}, the file ends at byte {len}")]
    Truncated {
        path: PathBuf,
        what: &'static str,
        needed: u64,
        len: u64,
    },
    #[error("{path}: {extra} bytes after the payload's end at byte {end}: not a checkpoint this engine wrote")]
    TrailingBytes { path: PathBuf, end: u64, extra: u64 },
    #[error("{path}: checkpoint checksum mismatch (stored {stored:08x}, computed {computed:08x}): the file is corrupt")]
    Checksum {
        path: PathBuf,
        stored: u32,
        computed: u32,
    },
    #[error("{path}: the checkpoint payload (from byte 52) does not decode: {detail}")]
    Decode { path: PathBuf, detail: String },
    #[error("{path}: a checkpoint of the {found} engine, but this is the {expected} engine")]
    WrongRole {
        path: PathBuf,
        expected: Role,
        found: Role,
    },
    #[error("{path}: written for scene hash {found:016x}, this run's is {expected:016x}: resume with the scene of the stopped run (only its end time may change)")]
    WrongCase {
        path: PathBuf,
        found: u64,
        expected: u64,
    },
    #[error("{path}: the checkpoint is at t = {time_s:e} s and the run ends at {end_time_s:e} s: give an end time (--duration, run.end_time_s) later than the checkpoint to continue the run")]
    EndNotAfter {
        path: PathBuf,
        time_s: f64,
        end_time_s: f64,
    },
    #[error("{dir}: no step with a valid checkpoint of {} to resume from", if *alone { "the engine" } else { "both engines" })]
    NoPair { dir: PathBuf, alone: bool },
}

impl CheckpointError {
    fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
        move |source| CheckpointError::Io {
            path: path.to_owned(),
            source,
        }
    }
}

/// The hash a checkpoint carries: xxh3-64 of the scene's values (serde JSON) with
/// `run.end_time_s` set to 0, so that only the end time may differ between the run that wrote
/// it and the run that resumes from it. Unlike the handshake's case hash
/// ([`cfddem_scene::Scene::hash`], the file's bytes) it ignores comments and layout: a
/// checkpoint is read only by the engine that wrote it, so it need not be language-neutral.
pub fn resume_hash(scene: &cfddem_scene::Scene) -> u64 {
    let mut values = scene.clone();
    values.run.end_time_s = 0.0;
    let json = serde_json::to_vec(&values).expect("a scene serialises to JSON");
    xxhash_rust::xxh3::xxh3_64(&json)
}

/// Refuses to resume from the checkpoint of coupling step `step` (in the file `path`) when
/// `scene` ends at or before it: there would be nothing to run.
pub fn check_end_time(
    path: &Path,
    step: u64,
    scene: &cfddem_scene::Scene,
) -> Result<(), CheckpointError> {
    if step < scene.coupling_steps() {
        return Ok(());
    }
    Err(CheckpointError::EndNotAfter {
        path: path.to_owned(),
        time_s: step as f64 * scene.coupling.dt_fluid_s,
        end_time_s: scene.run.end_time_s,
    })
}

/// Writes `state` as `role`'s checkpoint of coupling step `step` of `scene` into
/// `OUT/checkpoint/`, and logs where, how large and how long it took.
pub fn save<T: Serialize>(
    out: &Path,
    scene: &cfddem_scene::Scene,
    role: Role,
    step: u64,
    state: &T,
) -> Result<(), CheckpointError> {
    let t0 = std::time::Instant::now();
    let header = CheckpointHeader {
        role,
        case_hash: resume_hash(scene),
        step,
        time_s: step as f64 * scene.coupling.dt_fluid_s,
    };
    let (path, bytes) = write(&out.join(CHECKPOINT_DIR), &header, state)?;
    tracing::info!(
        step,
        bytes,
        seconds = t0.elapsed().as_secs_f64(),
        "checkpoint {}",
        path.display()
    );
    Ok(())
}

/// Reads `role`'s checkpoint that `--resume PATH` names (a file, or an output folder's newest
/// complete pair, of the DEM's file alone for a dry scene), checked against `scene` (its hash,
/// and an end after the checkpoint); returns its step and state.
pub fn load<T: DeserializeOwned>(
    path: &Path,
    scene: &cfddem_scene::Scene,
    role: Role,
) -> Result<(u64, T), CheckpointError> {
    let file = resolve(path, role, scene.is_dry())?;
    let (header, state) = read(&file, role, resume_hash(scene))?;
    check_end_time(&file, header.step, scene)?;
    tracing::info!(
        step = header.step,
        time_s = header.time_s,
        "resuming from {}",
        file.display()
    );
    Ok((header.step, state))
}

/// `<role>.<step, 10 digits>.ckpt`: names sort by step.
pub fn file_name(role: Role, step: u64) -> String {
    format!("{}.{step:010}.ckpt", role.as_str())
}

/// The role and step of a checkpoint file name.
pub fn parse_file_name(name: &str) -> Option<(Role, u64)> {
    let rest = name.strip_suffix(".ckpt")?;
    let (role, step) = rest.split_once('.')?;
    let role = match role {
        "fluid" => Role::Fluid,
        "dem" => Role::Dem,
        _ => return None,
    };
    Some((role, step.parse().ok()?))
}

/// Writes a checkpoint into `dir` atomically; returns its path and size in bytes.
pub fn write<T: Serialize>(
    dir: &Path,
    header: &CheckpointHeader,
    payload: &T,
) -> Result<(PathBuf, u64), CheckpointError> {
    std::fs::create_dir_all(dir).map_err(CheckpointError::io(dir))?;
    let body =
        bincode::serde::encode_to_vec(payload, bincode::config::standard()).map_err(|e| {
            CheckpointError::Decode {
                path: dir.to_owned(),
                detail: format!("encoding: {e}"),
            }
        })?;
    let mut bytes = Vec::with_capacity(HEADER_LEN + body.len());
    bytes.extend_from_slice(CHECKPOINT_MAGIC);
    bytes.extend_from_slice(&CHECKPOINT_FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&(header.role as u32).to_le_bytes());
    bytes.extend_from_slice(&header.case_hash.to_le_bytes());
    bytes.extend_from_slice(&header.step.to_le_bytes());
    bytes.extend_from_slice(&header.time_s.to_le_bytes());
    bytes.extend_from_slice(&(body.len() as u64).to_le_bytes());
    let crc = checksum(&bytes, &body);
    bytes.extend_from_slice(&crc.to_le_bytes());
    bytes.extend_from_slice(&body);
    let path = dir.join(file_name(header.role, header.step));
    let tmp = dir.join(format!(".{}.tmp", file_name(header.role, header.step)));
    {
        let mut f = File::create(&tmp).map_err(CheckpointError::io(&tmp))?;
        f.write_all(&bytes).map_err(CheckpointError::io(&tmp))?;
        f.sync_all().map_err(CheckpointError::io(&tmp))?;
    }
    std::fs::rename(&tmp, &path).map_err(CheckpointError::io(&path))?;
    // The rename itself is durable only once the folder is synced.
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(CheckpointError::io(dir))?;
    Ok((path, bytes.len() as u64))
}

fn checksum(header: &[u8], body: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(&header[..48]);
    h.update(body);
    h.finalize()
}

/// Reads and checks a checkpoint's header and checksum; returns the header and the payload.
pub fn read_bytes(path: &Path) -> Result<(CheckpointHeader, Vec<u8>), CheckpointError> {
    let mut bytes = std::fs::read(path).map_err(CheckpointError::io(path))?;
    let len = bytes.len() as u64;
    if len < 8 {
        return Err(CheckpointError::Truncated {
            path: path.to_owned(),
            what: "magic",
            needed: 8,
            len,
        });
    }
    if &bytes[..8] != CHECKPOINT_MAGIC {
        return Err(CheckpointError::NotACheckpoint {
            path: path.to_owned(),
        });
    }
    if len < HEADER_LEN as u64 {
        return Err(CheckpointError::Truncated {
            path: path.to_owned(),
            what: "header",
            needed: HEADER_LEN as u64,
            len,
        });
    }
    let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap());
    let u64_at = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().unwrap());
    let version = u32_at(8);
    if version != CHECKPOINT_FORMAT_VERSION {
        return Err(CheckpointError::Version {
            path: path.to_owned(),
            found: version,
        });
    }
    let body_len = u64_at(40);
    let end = (HEADER_LEN as u64).saturating_add(body_len);
    if end > len {
        return Err(CheckpointError::Truncated {
            path: path.to_owned(),
            what: "payload",
            needed: end,
            len,
        });
    }
    if end < len {
        return Err(CheckpointError::TrailingBytes {
            path: path.to_owned(),
            end,
            extra: len - end,
        });
    }
    let stored = u32_at(48);
    let computed = checksum(&bytes[..HEADER_LEN], &bytes[HEADER_LEN..]);
    if stored != computed {
        return Err(CheckpointError::Checksum {
            path: path.to_owned(),
            stored,
            computed,
        });
    }
    let role = Role::from_u32(u32_at(12)).ok_or_else(|| CheckpointError::Decode {
        path: path.to_owned(),
        detail: format!("role {} at byte 12", u32_at(12)),
    })?;
    let header = CheckpointHeader {
        role,
        case_hash: u64_at(16),
        step: u64_at(24),
        time_s: f64::from_le_bytes(bytes[32..40].try_into().unwrap()),
    };
    let payload = bytes.split_off(HEADER_LEN);
    Ok((header, payload))
}

/// Reads this engine's checkpoint: checks the file, that it is of `role` and of the run with
/// `case_hash`, and decodes the payload.
pub fn read<T: DeserializeOwned>(
    path: &Path,
    role: Role,
    case_hash: u64,
) -> Result<(CheckpointHeader, T), CheckpointError> {
    let (header, payload) = read_bytes(path)?;
    if header.role != role {
        return Err(CheckpointError::WrongRole {
            path: path.to_owned(),
            expected: role,
            found: header.role,
        });
    }
    if header.case_hash != case_hash {
        return Err(CheckpointError::WrongCase {
            path: path.to_owned(),
            found: header.case_hash,
            expected: case_hash,
        });
    }
    let (state, used) =
        bincode::serde::decode_from_slice::<T, _>(&payload, bincode::config::standard()).map_err(
            |e| CheckpointError::Decode {
                path: path.to_owned(),
                detail: e.to_string(),
            },
        )?;
    if used != payload.len() {
        return Err(CheckpointError::Decode {
            path: path.to_owned(),
            detail: format!(
                "the state ends at byte {} of {}",
                HEADER_LEN + used,
                HEADER_LEN + payload.len()
            ),
        });
    }
    Ok((header, state))
}

/// The two files of one step; the DEM's alone for a run without a fluid (a dry scene).
#[derive(Debug, Clone, PartialEq)]
pub struct CheckpointPair {
    pub step: u64,
    /// `None` in a run without a fluid.
    pub fluid: Option<PathBuf>,
    pub dem: PathBuf,
}

impl CheckpointPair {
    pub fn of(&self, role: Role) -> Option<&Path> {
        match role {
            Role::Fluid => self.fluid.as_deref(),
            Role::Dem => Some(&self.dem),
        }
    }
}

/// Checkpoint files in `dir`: (step, role, path), newest step first.
fn list(dir: &Path) -> Result<Vec<(u64, Role, PathBuf)>, CheckpointError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(CheckpointError::io(dir)(e)),
    };
    let mut found = Vec::new();
    for entry in entries.flatten() {
        if let Some((role, step)) = parse_file_name(&entry.file_name().to_string_lossy()) {
            found.push((step, role, entry.path()));
        }
    }
    found.sort_by(|a, b| b.0.cmp(&a.0).then((a.1 as u32).cmp(&(b.1 as u32))));
    Ok(found)
}

/// What a search for a pair to resume from found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PairSearch {
    /// The newest complete, valid pair, if any.
    pub pair: Option<CheckpointPair>,
    /// Why each newer step was passed over, newest first: one line each, naming the file.
    pub skipped: Vec<String>,
}

/// The newest step of `dir` (a checkpoint folder) whose fluid and DEM checkpoints both pass
/// [`read_bytes`], agree on the run and, with `case_hash`, belong to that run; `None` when
/// there is none. A newer step with a missing or damaged file is skipped with a warning naming
/// the file. `alone`: a run of the DEM without a fluid, whose DEM file is the whole pair.
pub fn latest_pair(dir: &Path, alone: bool) -> Result<Option<CheckpointPair>, CheckpointError> {
    let search = find_pair(dir, None, alone)?;
    for reason in &search.skipped {
        tracing::warn!("{reason}");
    }
    Ok(search.pair)
}

/// [`latest_pair`], saying why each newer step was passed over instead of logging it: for a
/// caller (the runner) that prints its own messages.
pub fn find_pair(
    dir: &Path,
    case_hash: Option<u64>,
    alone: bool,
) -> Result<PairSearch, CheckpointError> {
    let files = list(dir)?;
    let mut steps: Vec<u64> = files.iter().map(|f| f.0).collect();
    steps.dedup();
    let mut search = PairSearch::default();
    for step in steps {
        let path = |role| files.iter().find(|f| f.0 == step && f.1 == role);
        if alone {
            let Some(dem) = path(Role::Dem) else { continue };
            let reason = match read_bytes(&dem.2) {
                Ok((d, _)) if d.step != step => {
                    format!(
                        "{}: the checkpoint of step {step} says step {}",
                        dem.2.display(),
                        d.step
                    )
                }
                Ok((d, _)) if case_hash.is_some_and(|h| h != d.case_hash) => {
                    CheckpointError::WrongCase {
                        path: dem.2.clone(),
                        found: d.case_hash,
                        expected: case_hash.unwrap_or_default(),
                    }
                    .to_string()
                }
                Ok(_) => {
                    search.pair = Some(CheckpointPair {
                        step,
                        fluid: None,
                        dem: dem.2.clone(),
                    });
                    return Ok(search);
                }
                Err(e) => e.to_string(),
            };
            search.skipped.push(reason);
            continue;
        }
        let (Some(fluid), Some(dem)) = (path(Role::Fluid), path(Role::Dem)) else {
            search.skipped.push(format!(
                "checkpoint of step {step} is incomplete (one engine's file only)"
            ));
            continue;
        };
        let reason = match (read_bytes(&fluid.2), read_bytes(&dem.2)) {
            (Ok((f, _)), Ok((d, _)))
                if f.case_hash != d.case_hash || f.step != step || d.step != step =>
            {
                format!("checkpoints of step {step} disagree on the run or step")
            }
            (Ok((f, _)), Ok(_)) => match case_hash {
                Some(expected) if f.case_hash != expected => CheckpointError::WrongCase {
                    path: fluid.2.clone(),
                    found: f.case_hash,
                    expected,
                }
                .to_string(),
                _ => {
                    search.pair = Some(CheckpointPair {
                        step,
                        fluid: Some(fluid.2.clone()),
                        dem: dem.2.clone(),
                    });
                    return Ok(search);
                }
            },
            (Err(e), _) | (_, Err(e)) => e.to_string(),
        };
        search.skipped.push(reason);
    }
    Ok(search)
}

/// The checkpoint of `role` that `--resume PATH` names: PATH itself when it is a file, else the
/// `role` file of the [`latest_pair`] in PATH/checkpoint (or in PATH, when it is the checkpoint
/// folder itself); `alone` as for [`latest_pair`].
pub fn resolve(path: &Path, role: Role, alone: bool) -> Result<PathBuf, CheckpointError> {
    if path.is_file() {
        return Ok(path.to_owned());
    }
    let inner = path.join(CHECKPOINT_DIR);
    let dir = if inner.is_dir() {
        inner
    } else {
        path.to_owned()
    };
    match latest_pair(&dir, alone)?.and_then(|pair| pair.of(role).map(Path::to_owned)) {
        Some(file) => Ok(file),
        None => Err(CheckpointError::NoPair { dir, alone }),
    }
}

/// Deletes `role`'s checkpoints in `dir` whose step is not `keep` and lies on the side of it
/// `older` says. A file that cannot be deleted is logged and left.
pub fn remove_others(dir: &Path, role: Role, keep: u64, older: bool) {
    let Ok(files) = list(dir) else { return };
    for (step, r, path) in files {
        if r == role && step != keep && (step < keep) == older {
            if let Err(e) = std::fs::remove_file(&path) {
                tracing::warn!("{}: cannot delete an old checkpoint: {e}", path.display());
            }
        }
    }
}

/// Flushes an output file, forces it to disk and returns its length: the mark a checkpoint keeps
/// so that a resumed run can cut the file back to it.
pub fn sync_mark(w: &mut BufWriter<File>) -> std::io::Result<u64> {
    w.flush()?;
    let f = w.get_mut();
    f.sync_data()?;
    Ok(f.metadata()?.len())
}

/// Opens an output file of a resumed run for writing after its first `len` bytes (what it held
/// at the checkpoint), dropping what the stopped run wrote after the checkpoint.
pub fn reopen_at(path: &Path, len: u64) -> std::io::Result<File> {
    let mut f = std::fs::OpenOptions::new().write(true).open(path)?;
    let found = f.metadata()?.len();
    if found < len {
        return Err(std::io::Error::other(format!(
            "holds {found} bytes, fewer than the {len} it held at the checkpoint (was it replaced?)"
        )));
    }
    f.set_len(len)?;
    f.seek(SeekFrom::End(0))?;
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(role: Role, step: u64) -> CheckpointHeader {
        CheckpointHeader {
            role,
            case_hash: 0xfeed,
            step,
            time_s: step as f64 * 1e-5,
        }
    }

    #[test]
    fn a_checkpoint_round_trips() {
        let dir = tempdir();
        let state = (vec![1.5f64, -0.0, f64::MIN_POSITIVE], 7u64);
        let (path, size) = write(&dir, &header(Role::Dem, 3), &state).unwrap();
        assert_eq!(path.file_name().unwrap(), "dem.0000000003.ckpt");
        assert_eq!(size, std::fs::metadata(&path).unwrap().len());
        let (h, back): (_, (Vec<f64>, u64)) = read(&path, Role::Dem, 0xfeed).unwrap();
        assert_eq!(h, header(Role::Dem, 3));
        assert_eq!(back.0[1].to_bits(), (-0.0f64).to_bits());
        assert_eq!(back, state);
        let e = read::<(Vec<f64>, u64)>(&path, Role::Dem, 0xbeef)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("scene hash 000000000000feed, this run's is 000000000000beef"),
            "{e}"
        );
        let e = read::<(Vec<f64>, u64)>(&path, Role::Fluid, 0xfeed)
            .unwrap_err()
            .to_string();
        assert!(e.contains("a checkpoint of the dem engine"), "{e}");
    }

    #[test]
    fn a_truncated_or_corrupted_checkpoint_is_refused_with_one_line() {
        let dir = tempdir();
        let (path, size) = write(&dir, &header(Role::Fluid, 2), &vec![0.25f64; 100]).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..size as usize - 10]).unwrap();
        let e = read_bytes(&path).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "{}: truncated checkpoint: the payload needs bytes up to {size}, the file ends at byte {}",
                path.display(),
                size - 10
            )
        );
        std::fs::write(&path, &bytes[..30]).unwrap();
        let e = read_bytes(&path).unwrap_err().to_string();
        assert!(
            e.contains("the header needs bytes up to 52, the file ends at byte 30"),
            "{e}"
        );
        let mut flipped = bytes.clone();
        flipped[400] ^= 0x10;
        std::fs::write(&path, &flipped).unwrap();
        let e = read_bytes(&path).unwrap_err().to_string();
        assert!(
            e.contains("checkpoint checksum mismatch") && !e.contains('\n'),
            "{e}"
        );
        // The step in the header is covered too.
        let mut flipped = bytes.clone();
        flipped[24] ^= 1;
        std::fs::write(&path, &flipped).unwrap();
        assert!(matches!(
            read_bytes(&path),
            Err(CheckpointError::Checksum { .. })
        ));
        std::fs::write(
            &path,
            b"not a checkpoint at all, longer than 52 bytes ........",
        )
        .unwrap();
        let e = read_bytes(&path).unwrap_err().to_string();
        assert!(e.contains("not a checkpoint file"), "{e}");
    }

    #[test]
    fn an_incomplete_or_damaged_pair_falls_back_to_the_previous_complete_one() {
        let dir = tempdir();
        assert_eq!(latest_pair(&dir, false).unwrap(), None);
        for step in [10, 20] {
            write(&dir, &header(Role::Fluid, step), &step).unwrap();
            write(&dir, &header(Role::Dem, step), &step).unwrap();
        }
        // Killed between the two engines' writes of step 30: only the DEM's is there.
        write(&dir, &header(Role::Dem, 30), &30u64).unwrap();
        // A leftover temporary file is not a checkpoint.
        std::fs::write(dir.join(".fluid.0000000030.ckpt.tmp"), b"partial").unwrap();
        let pair = latest_pair(&dir, false).unwrap().unwrap();
        assert_eq!(pair.step, 20);
        assert_eq!(pair.fluid, Some(dir.join("fluid.0000000020.ckpt")));
        // A run of the DEM alone: its file of step 30 is the whole pair.
        let alone = latest_pair(&dir, true).unwrap().unwrap();
        assert_eq!((alone.step, alone.fluid), (30, None));
        // A damaged file of step 20 sends the reader back to step 10.
        let f20 = dir.join("fluid.0000000020.ckpt");
        let len = std::fs::metadata(&f20).unwrap().len();
        std::fs::OpenOptions::new()
            .write(true)
            .open(&f20)
            .unwrap()
            .set_len(len - 1)
            .unwrap();
        assert_eq!(latest_pair(&dir, false).unwrap().unwrap().step, 10);
        assert_eq!(
            resolve(&dir, Role::Dem, false).unwrap(),
            dir.join("dem.0000000010.ckpt")
        );
        remove_others(&dir, Role::Dem, 20, true);
        assert!(!dir.join("dem.0000000010.ckpt").exists());
        assert!(dir.join("dem.0000000030.ckpt").exists());
        remove_others(&dir, Role::Dem, 20, false);
        assert!(!dir.join("dem.0000000030.ckpt").exists());
        assert!(dir.join("dem.0000000020.ckpt").exists());
        let empty = dir.join("empty");
        std::fs::create_dir(&empty).unwrap();
        let e = resolve(&empty, Role::Fluid, false).unwrap_err().to_string();
        assert!(
            e.ends_with("no step with a valid checkpoint of both engines to resume from"),
            "{e}"
        );
        let e = resolve(&empty, Role::Dem, true).unwrap_err().to_string();
        assert!(
            e.ends_with("no step with a valid checkpoint of the engine to resume from"),
            "{e}"
        );
    }

    #[test]
    fn an_output_file_is_cut_back_to_its_mark() {
        let dir = tempdir();
        let path = dir.join("series.csv");
        let mut w = BufWriter::new(File::create(&path).unwrap());
        writeln!(w, "a,b\n1,2").unwrap();
        let mark = sync_mark(&mut w).unwrap();
        writeln!(w, "3,4").unwrap();
        drop(w);
        let mut f = reopen_at(&path, mark).unwrap();
        writeln!(f, "5,6").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "a,b\n1,2\n5,6\n");
        let e = reopen_at(&path, 1000).unwrap_err().to_string();
        assert!(e.contains("fewer than the 1000"), "{e}");
    }

    #[test]
    fn the_resume_hash_leaves_the_end_time_out_and_nothing_else() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../cases/validation/settling-particles.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let scene = cfddem_scene::Scene::parse(&text, &path).unwrap();
        let longer = scene.clone().with_end_time(1.0, &path).unwrap();
        assert_ne!(scene.hash(), longer.hash(), "the handshake's hash keeps it");
        assert_eq!(resume_hash(&scene), resume_hash(&longer));
        // The same for an end time edited in the file.
        let edited = text.replace("end_time_s = 1e-3", "end_time_s = 2e-3");
        assert_ne!(edited, text);
        let edited = cfddem_scene::Scene::parse(&edited, &path).unwrap();
        assert_eq!(resume_hash(&scene), resume_hash(&edited));
        let heavier = cfddem_scene::Scene::parse(
            &text.replace("density_kg_m3 = 2600", "density_kg_m3 = 2601"),
            &path,
        )
        .unwrap();
        assert_ne!(resume_hash(&scene), resume_hash(&heavier));
        // An end at or before the checkpoint leaves nothing to run.
        let steps = scene.coupling_steps();
        check_end_time(&path, steps - 1, &scene).unwrap();
        let e = check_end_time(&path, steps, &scene)
            .unwrap_err()
            .to_string();
        assert!(e.contains("later than the checkpoint"), "{e}");
    }

    fn tempdir() -> PathBuf {
        use std::sync::atomic::{AtomicU32, Ordering};
        static N: AtomicU32 = AtomicU32::new(0);
        let dir = std::env::temp_dir().join(format!(
            "cfddem-ckpt-test-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::SeqCst)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }
}
