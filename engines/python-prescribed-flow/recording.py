"""Writer of the exchange recording `exchange.rec` (PROTOCOL.md section 8): a versioned header,
then frames of (length, CRC-32, payload), each payload one `Frame` in bincode 2 standard
encoding (Appendix A: variable-length integers, little-endian f64, no padding)."""

from __future__ import annotations

import struct
import zlib

import numpy as np

MAGIC = b"CFDDEMRX"
RECORDING_FORMAT_VERSION = 1
PROTOCOL_VERSION = 1

# Variant indices of `Frame`, `Role` (serde: fluid 0, dem 1) and `ControlKind` (Stop 0, Abort 1).
FRAME_HANDSHAKE, FRAME_PARTICLES, FRAME_FLUID, FRAME_CONTROL = 0, 1, 2, 3
ROLE_INDEX = {1: 0, 2: 1}
CONTROL_INDEX = {1: 0, 2: 1}


def varint(value: int) -> bytes:
    """bincode 2 varint, shortest form (Appendix A)."""
    if value < 251:
        return bytes([value])
    if value < 1 << 16:
        return b"\xfb" + struct.pack("<H", value)
    if value < 1 << 32:
        return b"\xfc" + struct.pack("<I", value)
    return b"\xfd" + struct.pack("<Q", value)


def f64(x: float) -> bytes:
    return struct.pack("<d", x)


def encode_records(records: np.ndarray) -> bytes:
    """`Vec<ParticleState>` or `Vec<FluidSample>`: count, then per record the id as a varint
    and the remaining f64 fields in layout order."""
    n = len(records)
    floats = np.ascontiguousarray(records).view(np.uint8).reshape(n, records.dtype.itemsize)[:, 8:]
    ids = records["id"]
    out = bytearray(varint(n))
    if n and int(ids.max()) < 251:
        # Every id fits one byte: one packed array holds the whole vector.
        packed = np.zeros(n, dtype=[("id", "u1"), ("f", "u1", (records.dtype.itemsize - 8,))])
        packed["id"] = ids
        packed["f"] = floats
        out += packed.tobytes()
    else:
        for i in range(n):
            out += varint(int(ids[i]))
            out += floats[i].tobytes()
    return bytes(out)


def _padded(text: str, size: int) -> bytes:
    """A zero-padded UTF-8 field, truncated at a character boundary (section 3.5)."""
    raw = text.encode("utf-8")[:size].decode("utf-8", errors="ignore").encode("utf-8")
    return raw.ljust(size, b"\0")


class ExchangeRecorder:
    """Buffers frames and writes them at `finish` (section 8.3: flushed at finalize or abort)."""

    def __init__(self, path: str, file):
        self.path = path
        self.file = file

    @staticmethod
    def create(path: str) -> "ExchangeRecorder":
        try:
            file = open(path, "wb")
            file.write(MAGIC + struct.pack("<II", RECORDING_FORMAT_VERSION, PROTOCOL_VERSION))
        except OSError as e:
            raise OSError(f"{path}: {e.strerror}") from e
        return ExchangeRecorder(path, file)

    def _frame(self, payload: bytes) -> None:
        self.file.write(struct.pack("<II", len(payload), zlib.crc32(payload) & 0xFFFFFFFF))
        self.file.write(payload)

    def handshake(self, h) -> None:
        name = _padded(h.engine_name, 32)
        version = _padded(h.engine_version, 16)
        self._frame(varint(FRAME_HANDSHAKE) + varint(h.protocol_version) + varint(h.role) + varint(h.case_hash)
                    + f64(h.dt_fluid_s) + f64(h.dt_dem_s) + varint(h.substeps) + f64(h.end_time_s)
                    + varint(h.particle_capacity) + name + version)

    def data(self, message: str, step: int, time_s: float, records: np.ndarray) -> None:
        index = FRAME_PARTICLES if message == "Particles" else FRAME_FLUID
        self._frame(varint(index) + varint(step) + f64(time_s) + encode_records(records))

    def control(self, from_role: int, kind: int, step: int, reason: str) -> None:
        raw = reason.encode("utf-8")
        self._frame(varint(FRAME_CONTROL) + varint(ROLE_INDEX[from_role]) + varint(CONTROL_INDEX.get(kind, 1))
                    + varint(step) + varint(len(raw)) + raw)

    def finish(self) -> None:
        if self.file is not None:
            self.file.close()
            self.file = None
