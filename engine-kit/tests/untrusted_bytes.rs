//! Property tests of the checkpoint reader on arbitrary and damaged files: whatever a
//! checkpoint file holds, `read` returns the state or a one-line error naming the file, never a
//! panic, and never allocates what the file cannot hold (damage is also tried with the checksum
//! made to match, so that it reaches the payload's decoder).
//!
//! The case count follows `PROPTEST_CASES` (default 256); `scripts/fuzz-readers` runs many more.

use coupling_protocol::Role;
use engine_kit::checkpoint::{read, write, CheckpointHeader};
use proptest::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A payload shaped like an engine's state: arrays of vectors and ids, a name, an option.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct State {
    positions: Vec<[f64; 3]>,
    ids: Vec<u64>,
    name: String,
    field: Option<Vec<f64>>,
}

const CASE_HASH: u64 = 0x0123_4567_89ab_cdef;

fn state(n: usize) -> State {
    State {
        positions: (0..n).map(|i| [i as f64, 0.5, -1.0]).collect(),
        ids: (0..n as u64).collect(),
        name: "bed".to_owned(),
        field: Some(vec![1.0; n]),
    }
}

/// Writes a good checkpoint of `n` particles into `dir` and returns its path.
fn good(dir: &Path, n: usize) -> PathBuf {
    let header = CheckpointHeader {
        role: Role::Dem,
        case_hash: CASE_HASH,
        step: 7,
        time_s: 7e-5,
    };
    write(dir, &header, &state(n)).unwrap().0
}

/// Recomputes the checksum (bytes 0..48 and the payload from byte 52, stored at byte 48: the
/// layout in engine-kit/src/checkpoint.rs) when the header is still long enough to hold it.
fn reseal(bytes: &mut [u8]) {
    if bytes.len() < 52 {
        return;
    }
    let mut h = crc32fast::Hasher::new();
    h.update(&bytes[..48]);
    h.update(&bytes[52..]);
    let crc = h.finalize();
    bytes[48..52].copy_from_slice(&crc.to_le_bytes());
}

fn read_is_safe(path: &Path) -> Result<(), TestCaseError> {
    if let Err(e) = read::<State>(path, Role::Dem, CASE_HASH) {
        let message = e.to_string();
        prop_assert!(!message.contains('\n'), "more than one line: {message}");
        prop_assert!(
            message.contains(&path.display().to_string()),
            "does not name the file: {message}"
        );
    }
    Ok(())
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_break_the_reader(
        bytes in proptest::collection::vec(any::<u8>(), 0..512),
        with_magic in any::<bool>(),
        resealed in any::<bool>(),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("dem.0000000007.ckpt");
        let mut bytes = bytes;
        if with_magic {
            // Past the magic and the format version, to reach the later checks.
            let mut head = b"CFDDEMCK".to_vec();
            head.extend_from_slice(&2u32.to_le_bytes());
            bytes.splice(0..bytes.len().min(12), head);
        }
        if resealed {
            reseal(&mut bytes);
        }
        std::fs::write(&path, &bytes).unwrap();
        read_is_safe(&path)?;
    }

    #[test]
    fn a_damaged_checkpoint_is_read_or_refused(
        n in 0usize..40,
        flips in proptest::collection::vec((any::<prop::sample::Index>(), 1..=255u8), 0..4),
        word in proptest::option::of((any::<prop::sample::Index>(), prop_oneof![
            Just(u64::MAX), Just(1u64 << 62), Just(1u64 << 40), any::<u64>()
        ])),
        cut in proptest::option::of(any::<prop::sample::Index>()),
        resealed in any::<bool>(),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let path = good(dir.path(), n);
        let mut bytes = std::fs::read(&path).unwrap();
        for (at, bits) in flips {
            let i = at.index(bytes.len());
            bytes[i] ^= bits;
        }
        if let Some((at, value)) = word {
            let i = at.index(bytes.len() - 7);
            bytes[i..i + 8].copy_from_slice(&value.to_le_bytes());
        }
        if let Some(at) = cut {
            let len = at.index(bytes.len());
            bytes.truncate(len);
        }
        if resealed {
            reseal(&mut bytes);
        }
        std::fs::write(&path, &bytes).unwrap();
        read_is_safe(&path)?;
    }
}

/// The reader gives back what was written: the property tests above start from good files.
#[test]
fn a_good_checkpoint_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = good(dir.path(), 25);
    let (header, back) = read::<State>(&path, Role::Dem, CASE_HASH).unwrap();
    assert_eq!((header.step, back), (7, state(25)));
}
