"""The scene file as a prescribed-flow fluid engine reads it (PROTOCOL.md section 10): TOML,
optionally laid over a `base` scene, hashed as section 5 says, and validated for every key
this engine uses. Keys of the DEM (`[dem]`, `[domain]`, ...) are left to the DEM engine."""

from __future__ import annotations

import math
import os
import struct
from dataclasses import dataclass

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib  # type: ignore[no-redef]

import xxhash

from protocol import short

STANDARD_GRAVITY_M_S2 = 9.80665
DRAG_LAWS = ("stokes", "schiller-naumann", "morsi-alexander", "paper-eq24", "di-felice")


class SceneError(Exception):
    """A scene that cannot be used; `str()` names the file and the key."""


@dataclass(frozen=True)
class Flow:
    """`fluid.flow`: `uniform` (velocity_m_s) or `shear` (u_x = rate_1_s * (z - z0_m))."""

    kind: str
    velocity_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rate_1_s: float = 0.0
    z0_m: float = 0.0


@dataclass(frozen=True)
class Scene:
    path: str
    name: str
    end_time_s: float
    dt_fluid_s: float
    dt_dem_s: float
    substeps: int
    drag_law: str
    timeout_s: float
    connect_timeout_s: float
    fluid_density_kg_m3: float
    fluid_viscosity_pa_s: float
    flow: Flow
    particle_capacity: int
    output_interval_s: float
    file_hash: int

    @property
    def coupling_steps(self) -> int:
        """N = round(end_time_s / dt_fluid_s) (section 6.1)."""
        return round(self.end_time_s / self.dt_fluid_s)

    @property
    def case_hash(self) -> int:
        """Section 5: the file hash, re-hashed with the end time's IEEE-754 bits as seed."""
        seed = int.from_bytes(struct.pack("<d", self.end_time_s), "little")
        return xxhash.xxh3_64_intdigest(self.file_hash.to_bytes(8, "little"), seed=seed)


def _merge(base: dict, top: dict) -> None:
    """Lays `top` over `base`: tables merge key by key, anything else replaces (section 10.1)."""
    for key, value in top.items():
        if isinstance(base.get(key), dict) and isinstance(value, dict):
            _merge(base[key], value)
        else:
            base[key] = value


def _parse(raw: bytes, path: str) -> dict:
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise SceneError(f"{path}: {e}") from e


def _read(path: str) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError as e:
        raise SceneError(f"{path}: cannot read the case file: {e.strerror}") from e


def load(path: str, end_time_s: float | None = None) -> Scene:
    """Reads, merges, hashes and validates a scene; `end_time_s` is `--end-time`."""
    text = _read(path)
    table = _parse(text, path)
    label = path
    hashed = text
    if "base" in table:
        base = table.pop("base")
        if not isinstance(base, str):
            raise SceneError(f"{path}: `base` = {base!r}: must be a path string")
        base_path = os.path.join(os.path.dirname(path) or ".", base)
        base_text = _read(base_path)
        merged = _parse(base_text, base_path)
        if "base" in merged:
            raise SceneError(f"{base_path}: `base` = {base}: a base scene cannot have a base of its own")
        _merge(merged, table)
        table = merged
        label = f"{path} (on {base_path})"
        hashed = base_text + b"\0" + text
    particle_file = table.get("particles", {}).get("file") if isinstance(table.get("particles"), dict) else None
    if particle_file is not None:
        # Section 5: the particle file's bytes after a 0 byte (relative to the scene's folder).
        if not isinstance(particle_file, str):
            raise SceneError(f"{path}: `particles.file` = {particle_file!r}: must be a path string")
        hashed = hashed + b"\0" + _read(os.path.join(os.path.dirname(path) or ".", particle_file))
    file_hash = xxhash.xxh3_64_intdigest(hashed)
    return _validate(table, label, file_hash, end_time_s)


def _validate(t: dict, path: str, file_hash: int, end_time_override: float | None) -> Scene:
    def invalid(key, value, reason):
        return SceneError(f"{path}: `{key}` = {value}: {reason}")

    def section(name: str, required: bool = True) -> dict:
        s = t.get(name)
        if s is None and not required:
            return {}
        if not isinstance(s, dict):
            raise SceneError(f"{path}: missing table [{name}]" if s is None else f"{path}: `{name}` must be a table")
        return s

    def get(table: dict, sec: str, key: str, default=None):
        if key in table:
            return table[key]
        if default is None:
            raise SceneError(f"{path}: missing field `{key}` in [{sec}]")
        return default

    def number(table, sec, key, default=None, positive=True):
        v = get(table, sec, key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise invalid(f"{sec}.{key}", v, "must be a number")
        v = float(v)
        if positive and not (v > 0 and math.isfinite(v)):
            raise invalid(f"{sec}.{key}", short(v), "must be a finite number > 0")
        if not math.isfinite(v):
            raise invalid(f"{sec}.{key}", short(v), "must be finite")
        return v

    def integer(table, sec, key, minimum=1):
        v = get(table, sec, key)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise invalid(f"{sec}.{key}", v, "must be a whole number")
        if v < minimum:
            raise invalid(f"{sec}.{key}", v, f"must be at least {minimum}")
        return v

    def vector(table, sec, key, default):
        v = get(table, sec, key, default)
        if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
            raise invalid(f"{sec}.{key}", v, "must be an array of 3 numbers")
        if not all(math.isfinite(float(x)) for x in v):
            raise invalid(f"{sec}.{key}", v, "every component must be finite")
        return tuple(float(x) for x in v)

    run, coupling, fluid, particles = section("run"), section("coupling"), section("fluid"), section("particles")
    output = section("output", required=False)
    name = get(run, "run", "name")
    end_time = number(run, "run", "end_time_s")
    if end_time_override is not None:
        end_time = end_time_override
        if not (end_time > 0 and math.isfinite(end_time)):
            raise invalid("run.end_time_s", short(end_time), "must be a finite number > 0")
    dt_fluid = number(coupling, "coupling", "dt_fluid_s")
    dt_dem = number(coupling, "coupling", "dt_dem_s")
    substeps = integer(coupling, "coupling", "substeps")
    implied = substeps * dt_dem
    if abs(implied - dt_fluid) > 1e-9 * dt_fluid:
        raise invalid("coupling.dt_fluid_s", short(dt_fluid),
                      f"must equal coupling.substeps * coupling.dt_dem_s = {substeps} * {short(dt_dem)} = {short(implied)}")
    steps = end_time / dt_fluid
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        raise invalid("run.end_time_s", short(end_time), f"must be a whole number (>= 1) of fluid steps of {short(dt_fluid)} s")
    drag_law = get(coupling, "coupling", "drag_law", "stokes")
    if drag_law not in DRAG_LAWS:
        raise invalid("coupling.drag_law", f'"{drag_law}"', "must be one of " + ", ".join(f'"{d}"' for d in DRAG_LAWS))
    timeout = number(coupling, "coupling", "timeout_s", 60.0)
    connect_timeout = number(coupling, "coupling", "connect_timeout_s", 30.0)
    solver = get(fluid, "fluid", "solver", "prescribed-flow")
    if solver != "prescribed-flow":
        raise invalid("fluid.solver", f'"{solver}"', 'this engine runs only "prescribed-flow" (use fluid-solver for other solvers)')
    density = number(fluid, "fluid", "density_kg_m3")
    viscosity = number(fluid, "fluid", "viscosity_pa_s")
    flow_table = get(fluid, "fluid", "flow", {"kind": "uniform"})
    if not isinstance(flow_table, dict):
        raise invalid("fluid.flow", flow_table, "must be a table with a `kind`")
    kind = flow_table.get("kind")
    if kind == "uniform":
        flow = Flow("uniform", velocity_m_s=vector(flow_table, "fluid.flow", "velocity_m_s", [0.0, 0.0, 0.0]))
    elif kind == "shear":
        flow = Flow("shear", rate_1_s=number(flow_table, "fluid.flow", "rate_1_s", positive=False),
                    z0_m=number(flow_table, "fluid.flow", "z0_m", positive=False))
    else:
        raise invalid("fluid.flow.kind", f'"{kind}"', 'must be "uniform" or "shear"')
    capacity = integer(particles, "particles", "capacity")
    positions = particles.get("positions_m", [])
    if isinstance(positions, list) and len(positions) > capacity:
        raise invalid("particles.capacity", capacity, f"is smaller than the {len(positions)} initial positions")
    interval = number(output, "output", "interval_s", 0.0, positive=False)
    if interval < 0:
        raise invalid("output.interval_s", short(interval), "must be >= 0")
    return Scene(path=path, name=str(name), end_time_s=end_time, dt_fluid_s=dt_fluid, dt_dem_s=dt_dem, substeps=substeps,
                 drag_law=drag_law, timeout_s=timeout, connect_timeout_s=connect_timeout, fluid_density_kg_m3=density,
                 fluid_viscosity_pa_s=viscosity, flow=flow, particle_capacity=capacity, output_interval_s=interval,
                 file_hash=file_hash)
