"""The CFD-DEM coupling protocol, version 1, for an engine written in Python.

Written from `coupling-protocol/PROTOCOL.md` alone (section numbers below refer to it): the
record layouts (section 3), the handshake (4), the step rules and the wait loop (6, 7) over the
PyPI `iceoryx2` 0.10.0 binding (2). Bulk records are read and written in place in the iceoryx2
samples through numpy views; nothing is serialised on the hot path.

The coupling object follows the preCICE shape: `initialize`, `receive`, `send`, `advance`,
`finalize`, `abort`; engine code never touches iceoryx2 itself.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import glob
import math
import os
import re
import time
from dataclasses import dataclass
from decimal import Decimal

import iceoryx2 as iox2
import numpy as np

from recording import ExchangeRecorder

PROTOCOL_VERSION = 1
ROLE_FLUID = 1
ROLE_DEM = 2
ROLE_NAMES = {ROLE_FLUID: "fluid", ROLE_DEM: "dem"}
CONTROL_STOP = 1
CONTROL_ABORT = 2
REASON_BYTES = 240

# Section 6.5 / 7.3: one wait slice, and when the liveness check starts.
WAIT_SLICE_S = 0.1
LIVENESS_AFTER_S = 0.1
# Section 4.2: the handshake subscriber is polled every 10 ms.
HANDSHAKE_POLL_S = 0.01


# --- Section 3: byte layouts -------------------------------------------------------------

class StepHeader(ctypes.Structure):
    """User header of both data services (section 3.1), 16 bytes."""

    _fields_ = [("step", ctypes.c_uint64), ("time_s", ctypes.c_double)]

    @staticmethod
    def type_name() -> str:
        return "cfddem::StepHeader"


class ParticleState(ctypes.Structure):
    """One record of a `particles` message, DEM -> fluid (section 3.2), 88 bytes."""

    _fields_ = [
        ("id", ctypes.c_uint64),
        ("position_m", ctypes.c_double * 3),
        ("velocity_m_s", ctypes.c_double * 3),
        ("radius_m", ctypes.c_double),
        ("momentum_from_fluid_n_s", ctypes.c_double * 3),
    ]

    @staticmethod
    def type_name() -> str:
        return "cfddem::ParticleState"


class FluidSample(ctypes.Structure):
    """One record of a `fluid` message, fluid -> DEM (section 3.3), 96 bytes."""

    _fields_ = [
        ("id", ctypes.c_uint64),
        ("fluid_velocity_m_s", ctypes.c_double * 3),
        ("fluid_fraction", ctypes.c_double),
        ("pressure_gradient_pa_m", ctypes.c_double * 3),
        ("drag_coefficient_n_s_m", ctypes.c_double),
        ("drag_force_n", ctypes.c_double * 3),
    ]

    @staticmethod
    def type_name() -> str:
        return "cfddem::FluidSample"


class ControlMessage(ctypes.Structure):
    """Payload of `control/<role>` (section 3.4), 256 bytes."""

    _fields_ = [
        ("kind", ctypes.c_uint32),
        ("reason_len", ctypes.c_uint32),
        ("step", ctypes.c_uint64),
        ("reason", ctypes.c_uint8 * REASON_BYTES),
    ]

    @staticmethod
    def type_name() -> str:
        return "cfddem::ControlMessage"


class HandshakeRecord(ctypes.Structure):
    """Payload of `handshake/<role>` (section 3.5), 104 bytes."""

    _fields_ = [
        ("protocol_version", ctypes.c_uint32),
        ("role", ctypes.c_uint32),
        ("case_hash", ctypes.c_uint64),
        ("dt_fluid_s", ctypes.c_double),
        ("dt_dem_s", ctypes.c_double),
        ("substeps", ctypes.c_uint64),
        ("end_time_s", ctypes.c_double),
        ("particle_capacity", ctypes.c_uint64),
        ("engine_name", ctypes.c_uint8 * 32),
        ("engine_version", ctypes.c_uint8 * 16),
    ]

    @staticmethod
    def type_name() -> str:
        return "cfddem::Handshake"


# numpy views of the same layouts (section 3.6), for in-place access to whole messages.
PARTICLE_STATE = np.dtype([("id", "<u8"), ("position_m", "<f8", (3,)), ("velocity_m_s", "<f8", (3,)),
                           ("radius_m", "<f8"), ("momentum_from_fluid_n_s", "<f8", (3,))])
FLUID_SAMPLE = np.dtype([("id", "<u8"), ("fluid_velocity_m_s", "<f8", (3,)), ("fluid_fraction", "<f8"),
                         ("pressure_gradient_pa_m", "<f8", (3,)), ("drag_coefficient_n_s_m", "<f8"),
                         ("drag_force_n", "<f8", (3,))])

for _ctype, _size in [(StepHeader, 16), (ParticleState, 88), (FluidSample, 96), (ControlMessage, 256), (HandshakeRecord, 104)]:
    assert ctypes.sizeof(_ctype) == _size and ctypes.alignment(_ctype) == 8, _ctype
assert PARTICLE_STATE.itemsize == 88 and FLUID_SAMPLE.itemsize == 96


def records_at(address: int, count: int, dtype: np.dtype) -> np.ndarray:
    """A writable numpy view of `count` records at `address` (sample memory, no copy)."""
    if count == 0:
        return np.zeros(0, dtype=dtype)
    buffer = (ctypes.c_char * (count * dtype.itemsize)).from_address(address)
    return np.frombuffer(buffer, dtype=dtype, count=count)


def short(x: float) -> str:
    """Shortest round-trip decimal without exponent, as Rust prints an f64 (1e-5 -> 0.00001)."""
    if not math.isfinite(x):
        return {math.inf: "inf", -math.inf: "-inf"}.get(x, "NaN")
    text = format(Decimal(repr(float(x))), "f")
    return text[:-2] if text.endswith(".0") else text


def sci(x: float) -> str:
    """Shortest round-trip digits in scientific notation, as Rust's `{:e}` (1e-5, 3.0000000000000004e-5, 0e0)."""
    if not math.isfinite(x):
        return short(x)
    sign, digits, exponent = Decimal(repr(float(x))).as_tuple()
    text = "".join(map(str, digits)).rstrip("0") or "0"
    power = exponent + len(digits) - 1 if text != "0" else 0
    mantissa = text[0] + ("." + text[1:] if len(text) > 1 else "")
    return f"{'-' if sign else ''}{mantissa}e{power}"


def sig10(x: float) -> str:
    """At most 10 significant digits, trailing zeros dropped, scientific (5e-6): PROTOCOL.md 4.3."""
    if not math.isfinite(x):
        return short(x)
    mantissa, exponent = f"{x:.9e}".split("e")
    mantissa = mantissa.rstrip("0").rstrip(".")
    return f"{mantissa}e{int(exponent)}"


def utf8_truncated(text: str, limit: int) -> bytes:
    """UTF-8 bytes of `text`, cut to at most `limit` bytes at a character boundary."""
    raw = text.encode("utf-8")
    if len(raw) <= limit:
        return raw
    return raw[:limit].decode("utf-8", errors="ignore").encode("utf-8")


def zero_padded(raw: bytes) -> str:
    """Text of a zero-padded UTF-8 field, up to the first zero byte."""
    return bytes(raw).split(b"\0", 1)[0].decode("utf-8", errors="replace")


# --- Section 4: the handshake ------------------------------------------------------------

@dataclass(frozen=True)
class Handshake:
    protocol_version: int
    role: int
    case_hash: int
    dt_fluid_s: float
    dt_dem_s: float
    substeps: int
    end_time_s: float
    particle_capacity: int
    engine_name: str
    engine_version: str

    def describe(self) -> str:
        """`<name> <version> (<role>)`, as messages name an engine (section 3.5)."""
        return f"{self.engine_name} {self.engine_version} ({ROLE_NAMES.get(self.role, 'unknown role')})"

    def to_record(self) -> HandshakeRecord:
        r = HandshakeRecord(self.protocol_version, self.role, self.case_hash, self.dt_fluid_s, self.dt_dem_s,
                            self.substeps, self.end_time_s, self.particle_capacity)
        for field, text, size in [("engine_name", self.engine_name, 32), ("engine_version", self.engine_version, 16)]:
            raw = utf8_truncated(text, size)
            ctypes.memmove(ctypes.addressof(r) + getattr(HandshakeRecord, field).offset, raw, len(raw))
        return r

    @staticmethod
    def from_record(r: HandshakeRecord) -> "Handshake":
        return Handshake(r.protocol_version, r.role, r.case_hash, r.dt_fluid_s, r.dt_dem_s, r.substeps,
                         r.end_time_s, r.particle_capacity, zero_padded(r.engine_name), zero_padded(r.engine_version))


def handshake_mismatches(mine: Handshake, theirs: Handshake) -> list[str]:
    """Every disagreement of section 4.3, each naming both values; empty when they agree."""
    me, them = mine.describe(), theirs.describe()
    found = []
    if mine.protocol_version != theirs.protocol_version:
        found.append(f"protocol version: {me} has {mine.protocol_version}, {them} has {theirs.protocol_version}")
    if mine.case_hash != theirs.case_hash:
        found.append(f"case hash: {me} has {mine.case_hash:016x}, {them} has {theirs.case_hash:016x}")
    for label, a, b in [("dt_fluid_s", mine.dt_fluid_s, theirs.dt_fluid_s), ("dt_dem_s", mine.dt_dem_s, theirs.dt_dem_s)]:
        if short(a) != short(b):
            found.append(f"{label}: {me} has {short(a)}, {them} has {short(b)}")
    if mine.substeps != theirs.substeps:
        found.append(f"substeps: {me} has {mine.substeps}, {them} has {theirs.substeps}")
    if short(mine.end_time_s) != short(theirs.end_time_s):
        found.append(f"end_time_s: {me} has {short(mine.end_time_s)}, {them} has {short(theirs.end_time_s)}")
    if mine.particle_capacity != theirs.particle_capacity:
        found.append(f"particle capacity: {me} has {mine.particle_capacity}, {them} has {theirs.particle_capacity}")
    other = ROLE_DEM if mine.role == ROLE_FLUID else ROLE_FLUID
    if theirs.role != other:
        found.append(f"role: {me} expects a peer of the other role, {them} is not")
    for h in (mine, theirs):
        implied = h.substeps * h.dt_dem_s
        if abs(implied - h.dt_fluid_s) > 1e-9 * h.dt_fluid_s:
            found.append(f"time steps of {h.describe()}: dt_fluid_s = {short(h.dt_fluid_s)} but substeps * dt_dem_s = "
                         f"{h.substeps} * {short(h.dt_dem_s)} = {sig10(implied)}")
    return found


# --- Sections 6 and 7: the endpoint ------------------------------------------------------

class CouplingError(Exception):
    """A failure of the coupling (section 7.5); `str()` is the one line for the user."""


RUN_ID = re.compile(r"[A-Za-z0-9-]{1,40}")


def resource_prefix(run_id: str) -> str:
    """The iceoryx2 file prefix of a run (section 2.1)."""
    return f"cfddem_{run_id}_"


@dataclass
class EndpointConfig:
    run_id: str
    handshake: Handshake
    timeout_s: float
    connect_timeout_s: float
    record: str | None = None


class CouplingEndpoint:
    """One engine's side of a run: the eight services of section 2.3, the handshake, the step
    index and the wait loop. Use `initialize`, then `receive` / `send` / `advance` per step, then
    `finalize`, or `abort` on any error after the handshake."""

    def __init__(self, config: EndpointConfig):
        self.config = config
        self.mine = config.handshake
        self.role = ROLE_NAMES[self.mine.role]
        self.peer_role = ROLE_NAMES[ROLE_DEM if self.mine.role == ROLE_FLUID else ROLE_FLUID]
        self.peer: Handshake | None = None
        self.step = 0
        self.recorder: ExchangeRecorder | None = None
        self.node = None
        self.iox_config = None
        self._ports: dict[str, object] = {}

    # -- set-up ------------------------------------------------------------------------

    @staticmethod
    def initialize(config: EndpointConfig) -> "CouplingEndpoint":
        if not RUN_ID.fullmatch(config.run_id):
            raise CouplingError(f'invalid run id "{config.run_id}": use 1-40 characters from A-Z a-z 0-9 -')
        endpoint = CouplingEndpoint(config)
        try:
            endpoint._create_ports()
            endpoint._shake_hands()
        except BaseException:
            endpoint.close()
            raise
        return endpoint

    def _transport(self, what: str, action):
        try:
            return action()
        except Exception as e:  # iceoryx2 raises its own error types; name the step that failed
            raise CouplingError(f"shared-memory transport: {what}: {type(e).__name__} {e}") from e

    def _create_ports(self) -> None:
        run_id, role, peer = self.config.run_id, self.role, self.peer_role
        cfg = iox2.config.default()
        cfg.global_cfg.prefix = iox2.FileName.new(resource_prefix(run_id))  # section 2.1
        self.iox_config = cfg
        self.node = self._transport("create node", lambda: iox2.NodeBuilder.new().name(iox2.NodeName.new(role))
                                    .config(cfg).create(iox2.ServiceType.Ipc))
        self._transport("clean up dead nodes", self.node.try_cleanup_dead_nodes)
        capacity = self.mine.particle_capacity
        out_type, in_type = (FluidSample, ParticleState) if role == "fluid" else (ParticleState, FluidSample)
        out_name, in_name = ("fluid", "particles") if role == "fluid" else ("particles", "fluid")

        def data_service(name, record_type):
            return self._transport(f"open service cfddem/{run_id}/{name}", lambda: (
                self.node.service_builder(iox2.ServiceName.new(f"cfddem/{run_id}/{name}"))
                .publish_subscribe(iox2.Slice[record_type]).user_header(StepHeader)
                .max_publishers(1).max_subscribers(1).history_size(0).open_or_create()))

        def fixed_service(name, payload_type):
            return self._transport(f"open service cfddem/{run_id}/{name}", lambda: (
                self.node.service_builder(iox2.ServiceName.new(f"cfddem/{run_id}/{name}"))
                .publish_subscribe(payload_type).max_publishers(1).max_subscribers(1).history_size(1).open_or_create()))

        def event_service(name):
            return self._transport(f"open service cfddem/{run_id}/{name}", lambda: (
                self.node.service_builder(iox2.ServiceName.new(f"cfddem/{run_id}/{name}"))
                .event().max_notifiers(1).max_listeners(1).open_or_create()))

        # Section 2.5: every port exists before the handshake goes out.
        out_service, in_service = data_service(out_name, out_type), data_service(in_name, in_type)
        p = self._ports
        p["data_pub"] = self._transport("create data publisher", lambda: out_service.publisher_builder()
                                        .initial_max_slice_len(capacity)
                                        .allocation_strategy(iox2.AllocationStrategy.Static).create())
        p["data_sub"] = self._transport("create data subscriber", lambda: in_service.subscriber_builder().create())
        ctrl_out, ctrl_in = fixed_service(f"control/{role}", ControlMessage), fixed_service(f"control/{peer}", ControlMessage)
        p["ctrl_pub"] = self._transport("create control publisher", lambda: ctrl_out.publisher_builder().create())
        p["ctrl_sub"] = self._transport("create control subscriber", lambda: ctrl_in.subscriber_builder().create())
        hs_out, hs_in = fixed_service(f"handshake/{role}", HandshakeRecord), fixed_service(f"handshake/{peer}", HandshakeRecord)
        p["hs_pub"] = self._transport("create handshake publisher", lambda: hs_out.publisher_builder().create())
        p["hs_sub"] = self._transport("create handshake subscriber", lambda: hs_in.subscriber_builder().create())
        wake_own, wake_peer = event_service(f"wake/{role}"), event_service(f"wake/{peer}")
        p["listener"] = self._transport("create listener", lambda: wake_own.listener_builder().create())
        p["notifier"] = self._transport("create notifier", lambda: wake_peer.notifier_builder().create())
        self._services = [out_service, in_service, ctrl_out, ctrl_in, hs_out, hs_in, wake_own, wake_peer]

    def _terminated(self) -> bool:
        """Section 7.4: a SIGINT/SIGTERM caught by iceoryx2's handlers."""
        try:
            self.node.wait(iox2.Duration.from_millis(0))
            return False
        except Exception:
            return True

    def _shake_hands(self) -> None:
        p = self._ports
        self._transport("publish the handshake", lambda: p["hs_pub"].send_copy(self.mine.to_record()))
        start = time.monotonic()
        limit = self.config.connect_timeout_s
        while True:
            p["hs_pub"].update_connections()  # section 4.2 step 2: deliver history to a late peer
            sample = p["hs_sub"].receive()
            if sample is not None:
                self.peer = Handshake.from_record(sample.payload().contents)
                del sample
                break
            ctrl = p["ctrl_sub"].receive()
            if ctrl is not None:
                kind, step, reason = self._control_fields(ctrl)
                del ctrl  # a sample kept alive (e.g. by a traceback) keeps the node alive
                if kind != CONTROL_STOP:
                    raise CouplingError(f"peer {self.peer_role} aborted at step {step}: {reason}")
            if self._terminated():
                raise CouplingError("interrupted by a termination signal")
            waited = time.monotonic() - start
            if waited > limit:
                raise CouplingError(f"peer {self.peer_role} did not shake hands within {waited:.1f} s "
                                    "(is its engine running with the same --run-id?)")
            time.sleep(HANDSHAKE_POLL_S)
        p["hs_pub"].update_connections()
        self._notify()
        mismatches = handshake_mismatches(self.mine, self.peer)
        if not mismatches:
            # Section 4.2 step 5: connect the control subscriber now (Open point 7).
            ctrl = p["ctrl_sub"].receive()
            if ctrl is not None:
                kind, step, reason = self._control_fields(ctrl)
                del ctrl
                if kind != CONTROL_STOP:
                    raise CouplingError(f"peer {self._peer_name()} aborted at step {step}: {reason}")
        if mismatches:
            reason = "handshake refused: " + "; ".join(mismatches)
            self._send_control(CONTROL_ABORT, reason)
            raise CouplingError(reason)
        if self.config.record:
            self.recorder = ExchangeRecorder.create(self.config.record)
            fluid, dem = (self.mine, self.peer) if self.role == "fluid" else (self.peer, self.mine)
            self.recorder.handshake(fluid)
            self.recorder.handshake(dem)

    # -- messages ----------------------------------------------------------------------

    def _notify(self) -> None:
        with contextlib.suppress(Exception):  # latency only (section 6.4): a lost wake is seen next slice
            self._ports["notifier"].notify()

    @staticmethod
    def _control_fields(sample) -> tuple[int, int, str]:
        c = sample.payload().contents
        n = min(c.reason_len, REASON_BYTES)
        fields = c.kind, c.step, bytes(c.reason[:n]).decode("utf-8", errors="replace")
        del c
        sample.delete()
        return fields

    def _send_control(self, kind: int, reason: str) -> None:
        raw = utf8_truncated(reason, REASON_BYTES)
        msg = ControlMessage(kind, len(raw), self.step)
        ctypes.memmove(ctypes.addressof(msg) + ControlMessage.reason.offset, raw, len(raw))
        self._transport("send a control message", lambda: self._ports["ctrl_pub"].send_copy(msg))
        self._notify()

    def _peer_name(self) -> str:
        return self.peer.describe() if self.peer else self.peer_role

    def _check_peer_alive(self) -> None:
        """Section 7.3."""
        state = self.node.try_cleanup_dead_nodes()
        if state.cleanups > 0 or state.failed_cleanups > 0:
            raise CouplingError(f"peer {self._peer_name()} died (its process ended without shutting down); "
                                "its shared memory was cleaned up")
        for node in iox2.Node.list(iox2.ServiceType.Ipc, self.iox_config):
            if isinstance(node, iox2.NodeState.Alive):
                details = node._0.details
                if details is not None and details.name.as_str() == self.peer_role:
                    return
        raise CouplingError(f"peer {self._peer_name()} left the run without a stop message")

    def _wait(self, waiting_for: str, expected_step: int | None):
        """Section 6.5: returns a data sample, or None when the peer sent `Stop`."""
        p = self._ports
        start = time.monotonic()
        while True:
            if expected_step is not None:
                sample = self._transport("receive", p["data_sub"].receive)
                if sample is not None:
                    return sample
            ctrl = p["ctrl_sub"].receive()
            if ctrl is not None:
                kind, step, reason = self._control_fields(ctrl)
                del ctrl
                if kind == CONTROL_STOP:
                    if expected_step is None:
                        return None
                    raise CouplingError(f"peer {self._peer_name()} stopped the run while this engine waited for {waiting_for}")
                raise CouplingError(f"peer {self._peer_name()} aborted at step {step}: {reason}")
            if self._terminated():
                raise CouplingError("interrupted by a termination signal")
            waited = time.monotonic() - start
            if waited > LIVENESS_AFTER_S:
                self._check_peer_alive()
            if waited > self.config.timeout_s:
                raise CouplingError(f"peer {self._peer_name()} sent nothing for {waited:.1f} s while this "
                                    f"engine waited for {waiting_for} (raise coupling.timeout_s if its steps are this slow)")
            try:
                p["listener"].timed_wait(iox2.Duration.from_secs_f64(WAIT_SLICE_S))
            except Exception:
                pass  # an interrupt only ends this slice; the next round reports the signal

    def _check_step(self, message: str, got: int, time_s: float, expected: int) -> None:
        """Section 6.3 and the time stamp rule of 6.1."""
        if got != expected:
            kind = ("a repeat of an old step" if got < expected else
                    "a step from the future" if got == expected + 1 else "a gap in the steps")
            raise CouplingError(f"{message} from peer {self._peer_name()} has step {got} but step {expected} was expected ({kind})")
        dt = self.mine.dt_fluid_s
        stamp = got * dt
        if abs(time_s - stamp) > 1e-9 * dt:
            raise CouplingError(f"protocol violation: {message} step {got} from peer {self._peer_name()} is stamped "
                                f"t = {sci(time_s)} s, not step * dt_fluid_s = {sci(stamp)} s")

    @contextlib.contextmanager
    def receive(self):
        """Waits for the peer's next data message and yields `(time_s, records)`: a read-only
        numpy view of the records inside the sample, valid only inside the `with` block."""
        fluid_side = self.role == "fluid"
        message, dtype = ("Particles", PARTICLE_STATE) if fluid_side else ("Fluid", FLUID_SAMPLE)
        expected = self.step if fluid_side else self.step + 1
        sample = self._wait(f"{message} step {expected}", expected)
        records = None
        try:
            header = sample.user_header().contents
            step, time_s = header.step, header.time_s
            del header
            self._check_step(message, step, time_s, expected)
            # NOTE: the binding's Slice.len() counts bytes in 0.10.0; the header counts records.
            count = sample.header.number_of_elements
            if count > self.mine.particle_capacity:
                raise CouplingError(f"{count} records exceed the particle capacity {self.mine.particle_capacity} "
                                    "agreed in the handshake (raise particles.capacity)")
            records = records_at(sample.payload_ptr, count, dtype)
            records.flags.writeable = False
            if self.recorder:
                self.recorder.data(message, step, time_s, records)
            yield time_s, records
        finally:
            # Release the sample at once, also on an error: a sample that outlives this block
            # (held by a traceback) would keep the node alive past `close`.
            del records
            sample.delete()
            del sample

    def send(self, time_s: float, count: int, fill) -> None:
        """Publishes this engine's message of the current step: `fill(records)` writes the
        `count` records into the loaned sample in place."""
        fluid_side = self.role == "fluid"
        message, dtype = ("Fluid", FLUID_SAMPLE) if fluid_side else ("Particles", PARTICLE_STATE)
        step = self.step + 1 if fluid_side else self.step
        if count > self.mine.particle_capacity:
            raise CouplingError(f"{count} records exceed the particle capacity {self.mine.particle_capacity} "
                                "agreed in the handshake (raise particles.capacity)")
        sample = self._transport("loan a sample", lambda: self._ports["data_pub"].loan_slice_uninit(count))
        header = sample.user_header().contents
        header.step, header.time_s = step, time_s
        records = records_at(sample.payload_ptr, count, dtype)
        fill(records)
        if self.recorder:
            self.recorder.data(message, step, time_s, records)
        del records
        self._transport("send", lambda: sample.assume_init().send())
        self._notify()

    def advance(self) -> None:
        self.step += 1

    # -- the end -----------------------------------------------------------------------

    def finalize(self) -> None:
        """The orderly end: the fluid sends `Stop`; the DEM waits for it (section 6.2)."""
        try:
            if self.role == "fluid":
                self._send_control(CONTROL_STOP, "")
            else:
                self._wait("the stop message", None)
            if self.recorder:
                self.recorder.control(from_role=ROLE_FLUID, kind=CONTROL_STOP, step=self.step, reason="")
                self.recorder.finish()
                self.recorder = None
        finally:
            self.close()

    def abort(self, reason: str) -> None:
        """Section 7.2: tell the peer why this engine gives up. Never raises."""
        with contextlib.suppress(Exception):
            self._send_control(CONTROL_ABORT, reason)
        with contextlib.suppress(Exception):
            if self.recorder:
                self.recorder.control(from_role=self.mine.role, kind=CONTROL_ABORT, step=self.step, reason=reason)
                self.recorder.finish()
        self.recorder = None
        self.close()

    def close(self) -> None:
        """Drops every port and the node, then removes the domain's global management segment
        when no node of the run is left (section 7.6; this binding has no
        `remove_global_mgmt_segment`, so the file itself is unlinked)."""
        if self.recorder:
            with contextlib.suppress(Exception):
                self.recorder.finish()
            self.recorder = None
        for port in self._ports.values():
            with contextlib.suppress(Exception):
                port.delete()
        self._ports.clear()
        self._services = []
        if self.node is None:
            return
        self.node = None
        gc.collect()  # anything still holding a port or sample in a reference cycle goes now
        with contextlib.suppress(Exception):
            if not list(iox2.Node.list(iox2.ServiceType.Ipc, self.iox_config)):
                remove_global_mgmt_segment(self.config.run_id)


def remove_global_mgmt_segment(run_id: str) -> None:
    for path in glob.glob(f"/dev/shm/{glob.escape(resource_prefix(run_id))}*.global_mgmt"):
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
