"""The hub grading of the MPM mesh (sim/mpm/mesh.py ring_strides): what it does to the explicit
step and to the modes.

For each resolution and stiffness scale (membrane and tethers alike), uniform against graded:

- particle and spring counts, and the share of springs the kernel evaluates in bands;
- the true largest angular frequency of the tangent stiffness at the flat reference, the
  largest eigenvalue of M^-1/2 K M^-1/2 (scipy's eigsh), with K from the springs
  (k e e^T plus the geometric T / L (I - e e^T)) and the tether legs to a body held fixed;
- the minimum and median over springs of the spring-mass critical step 2 / sqrt(k (1/mi + 1/mj))
  and their ratio (how far the stiffest spring is from the typical one);
- B0, B1, B2 [f / f_spin] of the linear MPM (sim/mpm/linear.py, every particle's height free) for
  the deployment scenario's quarter panels: each the strongest wx line within the sweep's band of
  the FMM's mode, as the sweep's ``linear`` stage takes it, with that line's wx response
  (resolutions up to 16: the model is a dense eigenproblem of about twice the particle count,
  beyond the bench's budget at resolution 24, docs/validation.md), and the prestressed FMM in the
  checks' radial shapes (linear.prestressed_fmm, every resolution), which sees the mesh only
  through its masses and prestress.

Prints a table per quantity and ``BENCH`` lines last (benchmarks/record.py). No timing is
measured: every figure is a property of the mesh and does not depend on the machine.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

# One BLAS thread: the figures are no timings, and on the shared 2-core machine a multi-threaded
# dense eigensolve of the linear model runs many times slower than a single-threaded one.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402

from spinsail.pipeline.campaign.sweep import measured_modes  # noqa: E402
from spinsail.pipeline.checks.mpm_checks import REDUCED_MODEL_SHAPES  # noqa: E402
from spinsail.sim.config import load_config  # noqa: E402
from spinsail.sim.fmm import craft_modes  # noqa: E402
from spinsail.sim.mpm import kernel, linear  # noqa: E402
from spinsail.sim.mpm.mesh import build_mesh  # noqa: E402
from spinsail.sim.mpm.scenario import build_model, geometry_from_spacecraft, load_scenario, with_overrides  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / "sim" / "configs" / "ikaros.toml"
RESOLUTIONS = (8, 12, 16, 24)
LINEAR_RESOLUTIONS = (8, 12, 16)  # the full linear model's (see the docstring)
STIFFNESS = (0.01, 1.0)
# The deployment scenario's eq. (16) alpha is 1e-5 (a folded membrane); at the spinning flat
# equilibrium that Newton's method of linear.py seeks it does not converge for either mesh, so
# the linear modes use the free-oscillation scenario's 0.01 (a spring in compression at the
# equilibrium is then a little stiffer; both meshes alike).
LINEAR_ALPHA = 0.01
# eigsh's relative tolerance on the largest eigenvalue: far below the differences compared.
EIG_TOL = 1e-8


def tangent_stiffness(model, x: np.ndarray) -> sp.csr_matrix:
    """K (3N x 3N) of the springs and links at positions ``x`` [m], the body held fixed at the origin."""
    n = model.n_particles
    eye = np.eye(3)[None]

    def blocks(d, l0, k):
        length = np.linalg.norm(d, axis=1)
        e = d / length[:, None]
        ee = e[:, :, None] * e[:, None, :]
        return k[:, None, None] * ee + (k * (length - l0) / length)[:, None, None] * (eye - ee)

    rows, cols, vals = [], [], []

    def add(a, b, blk, sign):
        for r in range(3):
            for c in range(3):
                rows.append(3 * a + r)
                cols.append(3 * b + c)
                vals.append(sign * blk[:, r, c])

    i, j = model.spring_i, model.spring_j
    blk = blocks(x[j] - x[i], model.spring_l0, model.spring_k)
    add(i, i, blk, 1.0)
    add(j, j, blk, 1.0)
    add(i, j, blk, -1.0)
    add(j, i, blk, -1.0)
    add(model.link_p, model.link_p, blocks(model.link_attach_b - x[model.link_p], model.link_l0, model.link_k), 1.0)
    return sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(3 * n, 3 * n)).tocsr()


def omega_max(model, x: np.ndarray) -> float:
    """Largest angular frequency [rad/s] of M^-1/2 K M^-1/2."""
    s = sp.diags(np.repeat(1.0 / np.sqrt(model.mass), 3))
    lam = spla.eigsh(s @ tangent_stiffness(model, x) @ s, k=1, which="LA", return_eigenvectors=False, tol=EIG_TOL)
    return math.sqrt(float(lam[0]))


def spring_steps(model) -> np.ndarray:
    """Each spring's critical step 2 / sqrt(k (1/mi + 1/mj)) [s] (leapfrog, the pair alone)."""
    m = model.mass
    return 2.0 / np.sqrt(model.spring_k * (1.0 / m[model.spring_i] + 1.0 / m[model.spring_j]))


def mesh_row(geom, base, resolution: int, scale: float, graded: bool) -> dict:
    sc = with_overrides(base, resolution=resolution, stiffness_scale=scale, tether_stiffness_scale=scale,
                        hub_grading=graded)
    mesh = build_mesh(geom, resolution, split_quadrants=sc.split_quadrants, hub_grading=sc.hub_grading)
    model = build_model(mesh, sc)
    dt = spring_steps(model)
    lay = kernel.layout(model)
    return {"particles": model.n_particles, "springs": model.spring_i.size, "omega": omega_max(model, mesh.x0),
            "dt_min": float(dt.min()), "dt_median": float(np.median(dt)),
            "band_fill": lay.band_springs / model.spring_i.size, "bands": int(lay.band_offset.size)}


def linear_row(geom, craft, base, resolution: int, scale: float, graded: bool) -> dict:
    sc = with_overrides(base, resolution=resolution, stiffness_scale=scale, tether_stiffness_scale=scale,
                        hub_grading=graded, compression_alpha=LINEAR_ALPHA)
    sail = linear.spinning_sail(geom, sc, craft.spin_rate_hz)
    lines = linear.out_of_plane_modes(sail.prestress)
    fmm = craft_modes(craft)
    ref = [fmm.get(name) for name in ("B0", "B1", "B2")]
    b = measured_modes(lines.nu, lines.wx_response, ref)
    resp = [float(lines.wx_response[np.argmin(np.abs(lines.nu - v))]) for v in b]
    return {"B": b, "response": resp}


def reduced_row(geom, craft, base, resolution: int, scale: float, graded: bool) -> tuple[float, float, float]:
    sc = with_overrides(base, resolution=resolution, stiffness_scale=scale, tether_stiffness_scale=scale,
                        hub_grading=graded, compression_alpha=LINEAR_ALPHA)
    sail = linear.spinning_sail(geom, sc, craft.spin_rate_hz)
    return linear.prestressed_fmm(sail.prestress, sail.mesh.attachment_radius_m, REDUCED_MODEL_SHAPES)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--resolutions", type=int, nargs="+", default=list(RESOLUTIONS))
    ap.add_argument("--linear-resolutions", type=int, nargs="+", default=None,
                    help=f"resolutions of the full linear-mode table [default: {LINEAR_RESOLUTIONS}]")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    craft = load_config(CONFIG)
    geom = geometry_from_spacecraft(craft)
    base = load_scenario("deployment")
    bench = []
    print("largest tangent frequency and spring critical steps (deployment's quarter panels, flat reference)")
    print(f"{'res':>4} {'scale':>6} {'mesh':>8} {'N':>6} {'S':>6} {'omega_max':>10} {'dt_min':>9} {'dt_med':>9} "
          f"{'med/min':>7} {'bands':>5} {'in bands':>8}")
    for n in args.resolutions:
        for scale in STIFFNESS:
            rows = {}
            for graded in (False, True):
                r = rows[graded] = mesh_row(geom, base, n, scale, graded)
                name = "graded" if graded else "uniform"
                print(f"{n:>4} {scale:>6g} {name:>8} {r['particles']:>6} {r['springs']:>6} {r['omega']:>10.5g} "
                      f"{r['dt_min'] * 1e3:>8.4g}m {r['dt_median'] * 1e3:>8.4g}m {r['dt_median'] / r['dt_min']:>7.3f} "
                      f"{r['bands']:>5} {r['band_fill']:>8.3f}", flush=True)
                tag = f"mesh_{name}_r{n}_s{scale:g}"
                bench += [(f"{tag}_particles", r["particles"], "1"), (f"{tag}_springs", r["springs"], "1"),
                          (f"{tag}_omega_max", f"{r['omega']:.6g}", "rad/s"),
                          (f"{tag}_dt_spring_min", f"{r['dt_min'] * 1e3:.5g}", "ms"),
                          (f"{tag}_dt_spring_median", f"{r['dt_median'] * 1e3:.5g}", "ms"),
                          (f"{tag}_dt_median_over_min", f"{r['dt_median'] / r['dt_min']:.4g}", "1"),
                          (f"{tag}_band_fill", f"{r['band_fill']:.4f}", "1")]
            gain = rows[False]["omega"] / rows[True]["omega"]
            print(f"{'':>4} {'':>6} {'gain':>8} omega_max uniform / graded = {gain:.4f}")
            bench.append((f"mesh_omega_gain_r{n}_s{scale:g}", f"{gain:.4f}", "1"))
    print()
    print("linear MPM B0, B1, B2 [f / f_spin] (deployment's quarter panels; wx response of each line in brackets)")
    for n in args.linear_resolutions or LINEAR_RESOLUTIONS:
        for scale in STIFFNESS:
            for graded in (False, True):
                r = linear_row(geom, craft, base, n, scale, graded)
                name = "graded" if graded else "uniform"
                cells = " ".join(f"{b:.5f} [{a:.3f}]" for b, a in zip(r["B"], r["response"]))
                print(f"{n:>4} {scale:>6g} {name:>8} {cells}", flush=True)
                for mode, b in zip(("B0", "B1", "B2"), r["B"]):
                    bench.append((f"mesh_linear_{name}_r{n}_s{scale:g}_{mode}", f"{b:.6f}", "f/f_spin"))
    print()
    print(f"prestressed FMM in {REDUCED_MODEL_SHAPES} radial shapes: B0, B1, B2 [f / f_spin]")
    for n in args.resolutions:
        for scale in STIFFNESS:
            for graded in (False, True):
                b = reduced_row(geom, craft, base, n, scale, graded)
                name = "graded" if graded else "uniform"
                print(f"{n:>4} {scale:>6g} {name:>8} " + " ".join(f"{v:.5f}" for v in b), flush=True)
                for mode, v in zip(("B0", "B1", "B2"), b):
                    bench.append((f"mesh_reduced_{name}_r{n}_s{scale:g}_{mode}", f"{v:.6f}", "f/f_spin"))
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    for name, value, unit in bench:
        print(f"BENCH {name} {value} {unit}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
