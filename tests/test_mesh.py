"""The MPM mesh's hub grading (sim/mpm/mesh.py ring_strides): same sail, a longer explicit step."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree

from spinsail.core.errors import InputError
from spinsail.sim.mpm import kernel, linear
from spinsail.sim.mpm.mesh import MIN_HUB_COLUMNS, build_mesh, ring_strides
from spinsail.sim.mpm.scenario import (Scenario, build_model, load_scenario, load_scenarios, spin_axis_inertia,
                                       with_overrides)
from spinsail.sim.mpm.stage import particle_count

# The graded mesh's hole is a polygon of fewer chords, which changes the membrane's area and
# inertia a little; this bar is above the shift measured at resolution 8, the coarsest graded.
INERTIA_RTOL = 5e-4
# The linear model's B0, B1, B2 at resolution 8, graded against uniform: the measured shifts
# (docs/validation.md) are below this; B1 and B2 are the lines the mesh moves most.
MODES_RTOL = 5e-3


def _area(mesh) -> np.ndarray:
    p = mesh.x0[mesh.triangles]
    return 0.5 * np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2]


@pytest.mark.parametrize("graded", [False, True])
@pytest.mark.parametrize("split", [False, True])
def test_mass_is_membrane_patches_tips_and_tether_halves(craft, geom, graded, split):
    mesh = build_mesh(geom, 8, split_quadrants=split, hub_grading=graded)
    patches = sum(p.mass_kg * p.copies for p in craft.sail.patches)
    tethers_on_sail = 0.5 * craft.tether.mass_kg * craft.tether.count
    expected = (np.abs(_area(mesh)).sum() * craft.sail.areal_density_kg_m2 + patches + 4 * craft.sail.tip_mass_kg
                + tethers_on_sail)
    assert mesh.mass.sum() == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("resolution", [8, 16])
def test_graded_sail_has_the_uniform_sails_spin_axis_inertia(geom, resolution):
    j = {}
    for graded in (False, True):
        mesh = build_mesh(geom, resolution, split_quadrants=True, hub_grading=graded)
        j[graded] = spin_axis_inertia(mesh.x0, mesh) - mesh.body_inertia_kg_m2[2]  # the sail's share
    assert j[True] == pytest.approx(j[False], rel=INERTIA_RTOL)


@pytest.mark.parametrize("split", [False, True])
def test_graded_triangles_and_springs_are_not_degenerate(geom, split):
    mesh = build_mesh(geom, 16, split_quadrants=split, hub_grading=True)
    area = _area(mesh)
    assert np.all(np.abs(area) > 0)
    assert np.all(np.sign(area) == np.sign(area[0]))  # one orientation: no triangle folded over another
    assert np.all(mesh.spring_l0 > 0) and np.all(mesh.spring_k > 0)


@pytest.mark.parametrize("split", [False, True])
def test_every_graded_node_is_a_node_of_the_uniform_grid(geom, split):
    # On a radial line of the uniform grid and on its ring: the gathered start turns lines about their hinges.
    graded = build_mesh(geom, 16, split_quadrants=split, hub_grading=True)
    uniform = build_mesh(geom, 16, split_quadrants=split, hub_grading=False)
    dist, idx = cKDTree(uniform.x0).query(graded.x0)
    assert dist.max() < 1e-12
    np.testing.assert_array_equal(uniform.ring[idx], graded.ring)
    assert graded.x0.shape[0] < uniform.x0.shape[0]
    np.testing.assert_allclose(graded.x0[graded.corner_nodes], uniform.x0[uniform.corner_nodes], atol=1e-12)


def test_ring_strides_follow_the_documented_rule():
    for n in range(2, 41, 2):
        f = ring_strides(n, 1.80211, 10.0)
        assert np.all(ring_strides(n, 1.80211, 10.0, hub_grading=False) == 1)
        assert f[-1] == 1 and np.all(np.diff(f) <= 0)  # the outer ring is the full grid; never coarser outward
        assert set((f[:-1] // f[1:]).tolist()) <= {1, 2}  # 2:1 transitions
        cols = n // f
        assert np.all(cols * f == n) and np.all(cols % 2 == 0)  # whole, even column counts per panel
        assert np.all((cols >= MIN_HUB_COLUMNS) | (f == 1))
    f = ring_strides(16, 1.80211, 10.0)
    assert f[0] == 2  # the hub ring's spacing 2 pi ra / 64 is about half the radial 5.27 m / 16
    # A coarse ring's spacing reaches the shortest radial one; the first full ring's is below it.
    radial = (10.0 / math.sqrt(2) - 1.80211) / 16
    r = 1.80211 + np.arange(17) / 16 * (10.0 / math.sqrt(2) - 1.80211)
    circ = 2 * r * math.sin(math.pi / 64)
    last = int(np.flatnonzero(f == 2)[-1])
    assert circ[last] < radial <= circ[last + 1] and f[last] * circ[last] >= radial


@pytest.mark.parametrize("split", [False, True])
def test_particle_count_is_the_built_meshs(geom, split):
    for n in (2, 4, 6, 8, 12, 16, 24):
        for graded in (False, True):
            built = build_mesh(geom, n, split_quadrants=split, hub_grading=graded).x0.shape[0]
            assert particle_count(n, split, graded) == built
            assert particle_count(n, split, graded, geometry=geom) == built


def _omega_max(model, x: np.ndarray) -> float:
    """Largest angular frequency [rad/s] of M^-1/2 K M^-1/2 at the flat reference ``x`` [m], the body
    held fixed: no spring carries tension there, so K is the springs' and tether legs' k e e^T."""
    n = model.n_particles
    d = x[model.spring_j] - x[model.spring_i]
    e = d / np.linalg.norm(d, axis=1)[:, None]
    dl = model.link_attach_b - x[model.link_p]
    el = dl / np.linalg.norm(dl, axis=1)[:, None]
    rows, cols, vals = [], [], []
    for a, b, kk, ee, sign in ((model.spring_i, model.spring_i, model.spring_k, e, 1.0),
                               (model.spring_j, model.spring_j, model.spring_k, e, 1.0),
                               (model.spring_i, model.spring_j, model.spring_k, e, -1.0),
                               (model.spring_j, model.spring_i, model.spring_k, e, -1.0),
                               (model.link_p, model.link_p, model.link_k, el, 1.0)):
        for r in range(3):
            for c in range(3):
                rows.append(3 * a + r)
                cols.append(3 * b + c)
                vals.append(sign * kk * ee[:, r] * ee[:, c])
    k = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n, 3 * n))
    s = sp.diags(np.repeat(1.0 / np.sqrt(model.mass), 3))
    return math.sqrt(spla.eigsh((s @ k.tocsr() @ s), k=1, which="LA", return_eigenvectors=False, tol=1e-6)[0])


def test_graded_mesh_lowers_the_largest_tangent_frequency(geom):
    # The physics behind the longer step: the stiffest mode is no longer on the hub ring
    # (the measured gain per resolution: docs/validation.md).
    sc = Scenario(name="t", resolution=16, split_quadrants=True)
    omega = {}
    for graded in (False, True):
        mesh = build_mesh(geom, 16, split_quadrants=True, hub_grading=graded)
        omega[graded] = _omega_max(build_model(mesh, sc), mesh.x0)
    assert omega[False] >= 1.5 * omega[True]


def test_graded_linear_modes_are_the_uniform_ones(geom, craft):
    base = with_overrides(load_scenario("deployment"), resolution=8, compression_alpha=0.01)
    lines = {}
    for graded in (False, True):
        sail = linear.spinning_sail(geom, with_overrides(base, hub_grading=graded), craft.spin_rate_hz)
        m = linear.out_of_plane_modes(sail.prestress)
        # B0, B1, B2: the strongest wx line near each of the uniform mesh's (as the sweep takes them).
        ref = lines.get(False, (0.882, 1.50, 1.956))
        lines[graded] = [float(m.nu[np.argmax(np.where(np.abs(m.nu / b - 1) < 0.15, m.wx_response, -1))])
                         for b in ref]
    assert lines[True] == pytest.approx(lines[False], rel=MODES_RTOL)


@pytest.mark.parametrize("split", [False, True])
def test_graded_mesh_keeps_most_springs_in_the_kernels_bands(geom, split):
    # Ring-by-ring numbering still holds; only the 2:1 transition rows change the index offset
    # from one column to the next (their springs: bands of their own, or one by one).
    mesh = build_mesh(geom, 16, split_quadrants=split, hub_grading=True)
    lay = kernel.layout(build_model(mesh, Scenario(name="t", resolution=16, split_quadrants=split)))
    assert lay.band_springs >= 0.8 * mesh.springs.shape[0]


def test_hub_grading_is_a_scenario_key(tmp_path):
    assert Scenario(name="t").hub_grading is False  # off by default: it moves B1 and B2 (docs/validation.md)
    p = tmp_path / "s.toml"
    p.write_text("[scenario.a]\nhub_grading = true\n[scenario.b]\n")
    got = load_scenarios(p)
    assert got["a"].hub_grading is True and got["b"].hub_grading is False
    p.write_text('[scenario.a]\nhub_grading = "no"\n')
    with pytest.raises(InputError, match="hub_grading"):
        load_scenarios(p)
