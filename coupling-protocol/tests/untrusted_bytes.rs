//! Property tests of the recording reader on arbitrary and damaged bytes: whatever the file
//! holds, `Recording::parse` returns a recording or a one-line error, never a panic, and never
//! allocates what the file cannot hold (a length field of 2^62 once aborted every reader).
//!
//! The case count follows `PROPTEST_CASES` (default 256); `scripts/fuzz-readers` runs many more.

use coupling_protocol::Recording;
use proptest::prelude::*;
use std::path::{Path, PathBuf};

fn golden(name: &str) -> Vec<u8> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/golden")
        .join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Parses `bytes`; an error must be one line that names the file.
fn parse_is_safe(bytes: &[u8]) -> Result<(), TestCaseError> {
    let path = PathBuf::from("damaged.rec");
    if let Err(e) = Recording::parse(bytes, &path) {
        let message = e.to_string();
        prop_assert!(!message.contains('\n'), "more than one line: {message}");
        prop_assert!(
            message.contains("damaged.rec"),
            "does not name the file: {message}"
        );
    }
    Ok(())
}

/// A damage done to a good recording.
#[derive(Debug, Clone)]
enum Damage {
    /// Flip these bits of the byte at this fraction of the file.
    Flip(f64, u8),
    /// Write this 8-byte little-endian value (a length, a count) at this fraction.
    Word(f64, u64),
    /// Cut the file at this fraction.
    Truncate(f64),
}

fn damage() -> impl Strategy<Value = Damage> {
    let huge = prop_oneof![
        Just(u64::MAX),
        Just(1u64 << 62),
        Just(1u64 << 40),
        Just(u64::from(u32::MAX)),
        any::<u64>()
    ];
    prop_oneof![
        (0.0..1.0f64, 1..=255u8).prop_map(|(at, bits)| Damage::Flip(at, bits)),
        (0.0..1.0f64, huge).prop_map(|(at, v)| Damage::Word(at, v)),
        (0.0..1.0f64).prop_map(Damage::Truncate),
    ]
}

/// Applies `damages` to `bytes` in order.
fn apply(bytes: &mut Vec<u8>, damages: &[Damage]) {
    for d in damages {
        let at = |f: f64| ((f * bytes.len() as f64) as usize).min(bytes.len().saturating_sub(1));
        match *d {
            Damage::Flip(f, bits) if !bytes.is_empty() => {
                let i = at(f);
                bytes[i] ^= bits;
            }
            Damage::Word(f, v) if bytes.len() >= 8 => {
                let i = at(f).min(bytes.len() - 8);
                bytes[i..i + 8].copy_from_slice(&v.to_le_bytes());
            }
            Damage::Truncate(f) => bytes.truncate(at(f)),
            _ => {}
        }
    }
}

/// Recomputes the checksum of every frame whose length still fits the file, so that damage
/// inside a payload reaches the decoder instead of stopping at the checksum (the file layout of
/// coupling-protocol/PROTOCOL.md: a 16-byte file header, then frames of a u32 length, a u32
/// CRC-32 of the payload, and the payload).
fn reseal(bytes: &mut [u8]) {
    let mut offset = 16;
    while offset + 8 <= bytes.len() {
        let len = u32::from_le_bytes(bytes[offset..offset + 4].try_into().unwrap()) as usize;
        let start = offset + 8;
        if bytes.len() - start < len {
            return;
        }
        let crc = crc32fast::hash(&bytes[start..start + len]);
        bytes[offset + 4..offset + 8].copy_from_slice(&crc.to_le_bytes());
        offset = start + len;
    }
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_break_the_reader(
        bytes in proptest::collection::vec(any::<u8>(), 0..2048)
    ) {
        parse_is_safe(&bytes)?;
    }

    #[test]
    fn a_damaged_recording_is_read_or_refused(
        two_way in any::<bool>(),
        resealed in any::<bool>(),
        damages in proptest::collection::vec(damage(), 1..4),
    ) {
        let mut bytes = golden(if two_way { "two-way-short.rec" } else { "settling-short.rec" });
        apply(&mut bytes, &damages);
        if resealed {
            reseal(&mut bytes);
        }
        parse_is_safe(&bytes)?;
    }
}
