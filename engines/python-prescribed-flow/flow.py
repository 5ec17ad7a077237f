"""The prescribed-flow fluid (PROTOCOL.md section 11): an analytic velocity field from the
scene, unaffected by the particles (one-way coupling), sampled at every particle, with drag
from the scene's drag law. Vectorised over all records of a message with numpy; the
arithmetic follows the order section 11 gives, so Stokes drag matches the reference engine
bit for bit."""

from __future__ import annotations

import math

import numpy as np

from scene import Flow

# Morsi & Alexander (1972): (upper Re bound, a1, a2, a3) of C_D = a1 + a2/Re + a3/Re^2.
MORSI_ALEXANDER = [
    (0.1, 0.0, 24.0, 0.0),
    (1.0, 3.690, 22.73, 0.0903),
    (10.0, 1.222, 29.1667, -3.8889),
    (100.0, 0.6167, 46.50, -116.67),
    (1000.0, 0.3644, 98.33, -2778.0),
    (5000.0, 0.357, 148.62, -4.75e4),
    (10000.0, 0.46, -490.546, 57.87e4),
    (math.inf, 0.5191, -1662.5, 5.4167e6),
]


def re_correction(law: str, re: np.ndarray) -> np.ndarray:
    """C_D Re / 24, the factor by which a law exceeds Stokes drag (section 11.2)."""
    if law == "stokes":
        return np.ones_like(re)
    if law == "schiller-naumann":
        return 1.0 + 0.15 * np.power(re, 0.687)
    if law == "paper-eq24":
        return 1.0 + 0.15 * np.power(re, 0.681) + 0.407 * re / (24.0 * (1.0 + 8710.0 / np.maximum(re, 1e-300)))
    if law == "morsi-alexander":
        out = np.empty_like(re)
        done = np.zeros(re.shape, dtype=bool)
        for bound, a1, a2, a3 in MORSI_ALEXANDER:
            here = ~done & (re < bound) if math.isfinite(bound) else ~done
            if a1 == 0.0 and a3 == 0.0:
                out[here] = a2 / 24.0
            else:
                r = re[here]
                out[here] = (a1 * r + a2 + a3 / r) / 24.0
            done |= here
        return out
    if law == "di-felice":
        return (0.63 * np.sqrt(re) + 4.8) ** 2 / 24.0
    raise ValueError(f"unknown drag law {law}")


class PrescribedFlowField:
    def __init__(self, flow: Flow, drag_law: str, density_kg_m3: float, viscosity_pa_s: float):
        self.flow = flow
        self.drag_law = drag_law
        self.density = density_kg_m3
        self.viscosity = viscosity_pa_s

    def velocity(self, x: np.ndarray) -> np.ndarray:
        """Fluid velocity at positions `x` (n x 3), m/s."""
        u = np.zeros_like(x)
        if self.flow.kind == "uniform":
            u[:] = self.flow.velocity_m_s
        else:
            u[:, 0] = self.flow.rate_1_s * (x[:, 2] - self.flow.z0_m)
        return u

    def sample(self, particles: np.ndarray, out: np.ndarray) -> None:
        """Writes one `FluidSample` per `ParticleState` record into `out`, in the same order."""
        u = self.velocity(particles["position_m"])
        slip = u - particles["velocity_m_s"]
        speed = np.sqrt(slip[:, 0] * slip[:, 0] + slip[:, 1] * slip[:, 1] + slip[:, 2] * slip[:, 2])
        d = 2.0 * particles["radius_m"]
        stokes = 3.0 * math.pi * self.viscosity * d
        eps = 1.0  # free fluid: a prescribed flow carries no particle volume
        if self.drag_law == "di-felice":
            # Di Felice's voidage factor eps^(1 - chi), chi from the superficial Re (section 11.2).
            re = eps * self.density * d * speed / self.viscosity
            chi = 3.7 - 0.65 * np.exp(-((1.5 - np.log10(np.maximum(re, 1e-300))) ** 2) / 2.0)
            k = stokes * re_correction(self.drag_law, re) * np.power(eps, 1.0 - chi)
        else:
            k = stokes * re_correction(self.drag_law, self.density * d * speed / self.viscosity)
        out["id"] = particles["id"]
        out["fluid_velocity_m_s"] = u
        out["fluid_fraction"] = 1.0
        out["pressure_gradient_pa_m"] = 0.0
        out["drag_coefficient_n_s_m"] = k
        out["drag_force_n"] = k[:, None] * slip
