"""python-prescribed-flow: a fluid engine of the nZVI CFD-DEM co-simulation in Python.

Takes the fluid role (time master) of a coupled run: receives the DEM's particle states every
coupling step over iceoryx2 shared memory, samples the scene's prescribed flow (`fluid.flow`,
uniform or shear, unaffected by the particles) at every particle, evaluates drag with
`coupling.drag_law` and sends the samples back. Written from coupling-protocol/PROTOCOL.md
alone, as a second implementation of the protocol. Writes fluid_timeseries.csv to --out;
logs to stderr.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import NoReturn

ENGINE_NAME = "python-prescribed-flow"
ENGINE_VERSION = "0.1.0"


def fail(message: str, code: int = 1) -> NoReturn:
    print(f"{ENGINE_NAME}: error: {message}", file=sys.stderr, flush=True)
    sys.exit(code)


def log(message: str) -> None:
    print(f"{ENGINE_NAME}: {message}", file=sys.stderr, flush=True)


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog=ENGINE_NAME, description=__doc__.split("\n\n")[1])
    parser.add_argument("--case", required=True, metavar="CASE.toml", help="scene file (TOML); both engines must read the same one")
    parser.add_argument("--run-id", metavar="ID", help="run id shared with the peer engine (1-40 of A-Z a-z 0-9 -)")
    parser.add_argument("--out", default="out", metavar="DIR", help="output folder (created if missing); default: out")
    parser.add_argument("--record", metavar="FILE", help="record every exchanged message to FILE (PROTOCOL.md section 8)")
    parser.add_argument("--replay", metavar="FILE", help="not supported by this engine (use fluid-solver --replay)")
    parser.add_argument("--replay-tolerance", metavar="REL", type=float, help="not supported by this engine")
    parser.add_argument("--end-time", metavar="S", type=float, help="override the scene's run.end_time_s, seconds")
    parser.add_argument("--version", action="version", version=f"{ENGINE_NAME} {ENGINE_VERSION}")
    args = parser.parse_args(argv)
    if args.replay is not None or args.replay_tolerance is not None:
        parser.error("--replay is not supported by this engine: it runs against a live DEM only "
                     "(replay a recording with target/release/fluid-solver --replay FILE)")
    if args.run_id is None:
        parser.error("the following arguments are required: --run-id")
    return args


def main(argv: list[str]) -> int:
    args = parse_args(argv)
    try:
        import iceoryx2  # noqa: F401
        import numpy as np
        import xxhash  # noqa: F401
    except ModuleNotFoundError as e:
        fail(f"missing Python package {e.name}: run scripts/install-python-engine")

    import protocol
    import scene as scene_mod
    from flow import PrescribedFlowField

    try:
        scene = scene_mod.load(args.case, args.end_time)
    except scene_mod.SceneError as e:
        fail(str(e))
    try:
        os.makedirs(args.out, exist_ok=True)
        csv_path = os.path.join(args.out, "fluid_timeseries.csv")
        csv = open(csv_path, "w", buffering=1 << 16)
        csv.write("time_s,particles,momentum_to_particles_x_n_s,momentum_to_particles_y_n_s,momentum_to_particles_z_n_s\n")
    except OSError as e:
        fail(f"{args.out}: cannot write output: {e.strerror}")

    field = PrescribedFlowField(scene.flow, scene.drag_law, scene.fluid_density_kg_m3, scene.fluid_viscosity_pa_s)
    handshake = protocol.Handshake(
        protocol_version=protocol.PROTOCOL_VERSION, role=protocol.ROLE_FLUID, case_hash=scene.case_hash,
        dt_fluid_s=scene.dt_fluid_s, dt_dem_s=scene.dt_dem_s, substeps=scene.substeps, end_time_s=scene.end_time_s,
        particle_capacity=scene.particle_capacity, engine_name=ENGINE_NAME, engine_version=ENGINE_VERSION)
    config = protocol.EndpointConfig(run_id=args.run_id, handshake=handshake, timeout_s=scene.timeout_s,
                                     connect_timeout_s=scene.connect_timeout_s, record=args.record)
    try:
        endpoint = protocol.CouplingEndpoint.initialize(config)
    except (protocol.CouplingError, OSError) as e:
        fail(str(e))

    steps, dt = scene.coupling_steps, scene.dt_fluid_s
    log(f"fluid run starts (prescribed {scene.flow.kind} flow, drag law {scene.drag_law}): {steps} steps of "
        f"{protocol.short(dt)} s with peer {endpoint.peer.describe()}")
    failure = None
    try:
        for n in range(steps + 1):
            with endpoint.receive() as (_, particles):
                # Momentum the particles took from the fluid during the interval that just
                # ended: one-way coupling reports it, the prescribed flow does not lose it.
                j = particles["momentum_from_fluid_n_s"].sum(axis=0) if len(particles) else np.zeros(3)
                csv.write(f"{n * dt!r},{len(particles)},{j[0]!r},{j[1]!r},{j[2]!r}\n")
                if n == steps:
                    break
                endpoint.send((n + 1) * dt, len(particles), lambda out: field.sample(particles, out))
            endpoint.advance()
        csv.close()
    except (protocol.CouplingError, OSError) as e:
        failure = str(e)
    except BaseException as e:  # a bug: still tell the peer, once, then show the traceback
        endpoint.abort(f"{ENGINE_NAME}: {type(e).__name__}: {e}")
        raise
    if failure is not None:
        # Outside the except block, so the traceback (and any sample its frames hold) is gone
        # before the endpoint closes and looks whether it is the last node of the run.
        endpoint.abort(f"{ENGINE_NAME}: {failure}")
        fail(failure)
    try:
        endpoint.finalize()
    except (protocol.CouplingError, OSError) as e:
        fail(str(e))
    log("fluid run finished")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
