"""make bench-plume: cost of the plume force on a sail mesh, per thruster per call.

The MPM calls :func:`sim.plume.sail_particle_forces` once per firing thruster
per force evaluation (four per Runge-Kutta-Gill step) while a pulse is on. This
times it on a flat annular square sail of about N triangles, with and without
the body's shadow test. Prints BENCH lines.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from spinsail.sim.plume import PlumeParams, sail_particle_forces


def square_sail(half_diagonal_m: float, hole_m: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat square membrane in z = 0, corners on the axes, n x n cells, hole of radius hole_m."""
    side = half_diagonal_m * np.sqrt(2.0)
    s = np.linspace(-side / 2, side / 2, n + 1)
    ss, tt = np.meshgrid(s, s, indexing="ij")
    x = np.stack([(ss - tt).ravel() / np.sqrt(2), (ss + tt).ravel() / np.sqrt(2),
                  np.zeros(ss.size)], axis=1)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = (i * (n + 1) + j).ravel()
    b, c, d = a + n + 1, a + n + 2, a + 1
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    centres = x[tris].mean(axis=1)
    return x, tris[np.hypot(centres[:, 0], centres[:, 1]) > hole_m]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cells", type=int, default=32, help="cells along a sail edge (triangles ~ 2 cells^2)")
    ap.add_argument("--repeats", type=int, default=300, help="calls timed per case")
    args = ap.parse_args()
    params = PlumeParams(molar_mass_kg_mol=0.10203, heat_capacity_ratio=1.11,
                         stagnation_temperature_k=293.0, wall_temperature_k=300.0,
                         cosine_exponent=10.0, sigma_normal=0.9, sigma_tangential=0.9)
    x, tris = square_sail(10.0, 2.0, args.cells)
    nozzle, axis = np.array([0.8, 0.0, 0.4]), np.array([0.0, -0.8660254037844387, -0.5])
    for label, shadow in (("noshadow", {}), ("shadow", dict(body_radius_m=0.8, body_height_m=0.8))):
        sail_particle_forces(x, tris, nozzle, axis, 0.4, params, **shadow)
        t0 = time.perf_counter()
        for _ in range(args.repeats):
            sail_particle_forces(x, tris, nozzle, axis, 0.4, params, **shadow)
        per_call_ms = (time.perf_counter() - t0) / args.repeats * 1e3
        print(f"BENCH plume_sail_forces_{label}_{len(tris)}tri {per_call_ms:.4f} ms")


if __name__ == "__main__":
    main()
