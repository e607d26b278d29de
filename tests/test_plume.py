"""Thruster plume model (sim/plume.py): source flow, free-molecule impingement, bookkeeping.

Expected values come from closed forms derived in the docstrings or from
independent momentum balances of the molecular beam, never from the module
itself.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from spinsail.core.errors import InputError
from spinsail.sim import plume
from spinsail.sim.plume import PlumeParams, PulseTrain

# HFC-134a cold gas, as in the IKAROS [plume] table.
HFC134A = dict(molar_mass_kg_mol=0.10203, heat_capacity_ratio=1.11,
               stagnation_temperature_k=293.0, wall_temperature_k=300.0)
K_B = 1.380649e-23
N_A = 6.02214076e23


def params(**kw) -> PlumeParams:
    base = dict(HFC134A, profile="cosine_power", cosine_exponent=10.0,
                sigma_normal=0.9, sigma_tangential=0.8)
    base.update(kw)
    return PlumeParams(**base)


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def sphere_quadrature(n_mu: int = 240, n_phi: int = 480):
    """Unit vectors and solid-angle weights of a Gauss-Legendre x uniform grid on the sphere."""
    mu, w_mu = np.polynomial.legendre.leggauss(n_mu)
    phi = (np.arange(n_phi) + 0.5) * 2 * np.pi / n_phi
    mm, pp = np.meshgrid(mu, phi, indexing="ij")
    s = np.sqrt(1 - mm ** 2)
    dirs = np.stack([s * np.cos(pp), s * np.sin(pp), mm], axis=-1).reshape(-1, 3)
    w = (w_mu[:, None] * np.full(n_phi, 2 * np.pi / n_phi)[None, :]).reshape(-1)
    return dirs, w


PROFILES = [params(), params(cosine_exponent=2.0),
            params(profile="simons", simons_limit_angle_rad=math.radians(100.0))]


# ---- source flow ------------------------------------------------------------------


@pytest.mark.parametrize("p", PROFILES, ids=["cos^10", "cos^2", "simons100"])
@pytest.mark.parametrize("radius_m", [0.5, 7.0])
def test_mass_flux_through_any_sphere_equals_mass_flow(p, radius_m):
    nozzle = np.array([0.8, 0.0, 0.4])
    axis = unit([0.3, -0.8, -0.5])      # not aligned with the quadrature's pole
    dirs, w = sphere_quadrature()
    rho, e = plume.source_flow(nozzle + radius_m * dirs, nozzle, axis, 0.4, p)
    flux = np.sum(rho * p.limit_velocity_m_s * np.einsum("ij,ij->i", e, dirs) * radius_m ** 2 * w)
    assert flux == pytest.approx(plume.mass_flow_rate(0.4, p), rel=1e-6)


@pytest.mark.parametrize("p", PROFILES, ids=["cos^10", "cos^2", "simons100"])
def test_axial_momentum_flux_of_plume_equals_thrust(p):
    """Expansion into vacuum: nothing else acts on the gas, so its axial momentum flux is the thrust."""
    axis = unit([0.0, -0.866, -0.5])
    dirs, w = sphere_quadrature()
    rho, e = plume.source_flow(3.0 * dirs, np.zeros(3), axis, 0.4, p)
    momentum = np.sum(rho * p.limit_velocity_m_s ** 2 * (e @ axis) * 9.0 * w)
    assert momentum == pytest.approx(0.4, rel=1e-6)


def test_density_falls_as_inverse_square_along_a_ray():
    p = params()
    axis = unit([0, 0, 1])
    ray = unit([0.2, 0.1, 1.0])
    r = np.array([0.3, 1.0, 4.0, 12.0])
    rho, e = plume.source_flow(r[:, None] * ray, np.zeros(3), axis, 0.4, p)
    np.testing.assert_allclose(rho * r ** 2, rho[0] * r[0] ** 2, rtol=1e-12)
    np.testing.assert_allclose(e, np.tile(ray, (4, 1)), atol=1e-15)


def test_cosine_power_exhaust_velocity_is_limit_velocity_times_mean_cosine():
    """<cos theta> of cos^n on the forward hemisphere is (n + 1)/(n + 2)."""
    for n in (0.0, 3.0, 10.0):
        p = params(cosine_exponent=n)
        assert p.exhaust_velocity_m_s == pytest.approx(p.limit_velocity_m_s * (n + 1) / (n + 2), rel=1e-14)


# ---- impingement: closed forms and limits -------------------------------------------


def disc_mesh(radius_m: float, height_m: float, n_rings: int = 120, n_sectors: int = 240):
    """Triangulated disc in the plane z = height, normal -Z (facing a nozzle at the origin)."""
    r = np.linspace(0, radius_m, n_rings + 1)
    phi = np.linspace(0, 2 * np.pi, n_sectors, endpoint=False)
    pts = [np.array([0.0, 0.0, height_m])]
    for ri in r[1:]:
        pts.append(np.stack([ri * np.cos(phi), ri * np.sin(phi), np.full(n_sectors, height_m)], axis=1))
    x = np.vstack([pts[0][None, :]] + pts[1:])
    idx = lambda ring, k: 1 + (ring - 1) * n_sectors + (k % n_sectors)  # noqa: E731
    tris = [(0, idx(1, k + 1), idx(1, k)) for k in range(n_sectors)]
    for ring in range(1, n_rings):
        for k in range(n_sectors):
            a, b = idx(ring, k), idx(ring, k + 1)
            c, d = idx(ring + 1, k), idx(ring + 1, k + 1)
            tris += [(a, b, d), (a, d, c)]
    return x, np.array(tris)


def disc_axial_force(p: PlumeParams, radius_m: float, height_m: float) -> float:
    """Axial plume force on the disc, Richardson-extrapolated from two meshes (centroid rule: O(h^2))."""
    out = []
    for n_rings in (60, 120):
        x, tris = disc_mesh(radius_m, height_m, n_rings, 2 * n_rings)
        c, nrm, area = plume.triangle_elements(x, tris)
        fn, _ = plume.impingement_forces(c, nrm, area, np.zeros(3), np.array([0, 0, 1.0]), 0.4, p)
        out.append(fn.sum(axis=0)[2])
    return out[1] + (out[1] - out[0]) / 3.0


@pytest.mark.parametrize("n", [4.0, 10.0])
def test_disc_normal_to_plume_axis_matches_closed_form_free_molecule_force(n):
    """Disc of radius a at distance d on the axis of a cos^n plume, facing the nozzle.

    An element at angle theta from the axis, at range r = d / cos(theta), is hit
    at incidence alpha = theta; its area is dA = r^2 dOmega / cos(theta). With
    rho = mdot f / (u r^2), f = (n + 1) cos^n / (2 pi):

        p_i dA       = rho u^2 cos^2 dA           = mdot u f cos(theta) dOmega
        p_w dA       = rho u cos v_w dA           = mdot v_w f dOmega

    and only the axial component of p n dA survives (cos(theta) of the normal
    force, but the normal is the axis here, so all of it):

        F = (2 - sigma_n) mdot u (n + 1)/(n + 2) (1 - c0^(n + 2))
            + sigma_n mdot v_w (1 - c0^(n + 1)),        c0 = d / sqrt(d^2 + a^2)

    with v_w = sqrt(pi k T_w / (2 m)). The shear cancels by symmetry.
    """
    p = params(cosine_exponent=n)
    a_m, d_m = 2.0, 1.5
    x, tris = disc_mesh(a_m, d_m)
    c, nrm, area = plume.triangle_elements(x, tris)
    assert np.allclose(nrm, [0, 0, -1])
    fn, fs = plume.impingement_forces(c, nrm, area, np.zeros(3), np.array([0, 0, 1.0]), 0.4, p)
    mdot = 0.4 / (p.limit_velocity_m_s * (n + 1) / (n + 2))
    c0 = d_m / math.hypot(d_m, a_m)
    v_w = math.sqrt(math.pi * K_B * 300.0 / (2 * 0.10203 / N_A))
    expected = ((2 - p.sigma_normal) * mdot * p.limit_velocity_m_s * (n + 1) / (n + 2) * (1 - c0 ** (n + 2))
                + p.sigma_normal * mdot * v_w * (1 - c0 ** (n + 1)))
    total = fn.sum(axis=0)
    assert total[2] == pytest.approx(expected, rel=1e-3)
    assert disc_axial_force(p, a_m, d_m) == pytest.approx(expected, rel=2e-5)
    assert np.abs(total[:2]).max() < 1e-6 * expected
    assert np.abs(fs.sum(axis=0)).max() < 1e-6 * expected


def test_disc_normal_to_simons_plume_matches_quadrature_of_profile():
    """Same derivation as the cos^n disc, with the Simons profile integrated by quadrature."""
    p = params(profile="simons", simons_limit_angle_rad=math.radians(100.0))
    a_m, d_m = 3.0, 1.0
    th0 = math.atan2(a_m, d_m)
    k = 2 / (1.11 - 1)
    tm = math.radians(100.0)
    shape = lambda t: math.cos(math.pi * t / (2 * tm)) ** k  # noqa: E731
    norm = 2 * math.pi * integrate.quad(lambda t: shape(t) * math.sin(t), 0, tm, epsrel=1e-12)[0]
    mom = 2 * math.pi * integrate.quad(lambda t: shape(t) * math.sin(t) * math.cos(t), 0, th0)[0] / norm
    num = 2 * math.pi * integrate.quad(lambda t: shape(t) * math.sin(t), 0, th0)[0] / norm
    mdot = plume.mass_flow_rate(0.4, p)
    v_w = math.sqrt(math.pi * K_B * 300.0 / (2 * 0.10203 / N_A))
    expected = (2 - p.sigma_normal) * mdot * p.limit_velocity_m_s * mom + p.sigma_normal * mdot * v_w * num
    assert disc_axial_force(p, a_m, d_m) == pytest.approx(expected, rel=2e-5)


def test_small_plate_on_axis_feels_stagnation_free_molecule_pressure():
    """A plate of area A normal to the axis at distance d: F = A [(2 - s_n) rho u^2 + s_n rho u v_w],
    rho = mdot (n + 1) / (2 pi u d^2) for cos^n."""
    p = params()
    d_m, side = 2.0, 1e-4
    x = np.array([[0, 0, d_m], [side, 0, d_m], [0, side, d_m]])
    c, nrm, area = plume.triangle_elements(x, np.array([[0, 2, 1]]))
    fn, fs = plume.impingement_forces(c, nrm, area, np.zeros(3), np.array([0, 0, 1.0]), 0.4, p)
    u = p.limit_velocity_m_s
    mdot = 0.4 / (u * 11 / 12)
    rho = mdot * 11 / (2 * math.pi * u * d_m ** 2)
    v_w = math.sqrt(math.pi * K_B * 300.0 / (2 * 0.10203 / N_A))
    expected = area[0] * ((2 - 0.9) * rho * u ** 2 + 0.9 * rho * u * v_w)
    assert fn[0, 2] == pytest.approx(expected, rel=1e-4)   # centroid off-axis by side/3; normal -Z
    assert np.linalg.norm(fs[0]) < 1e-3 * expected


def test_diffuse_reemission_pressure_is_half_range_maxwellian_at_wall_temperature():
    """Re-emitted flux-weighted mean normal velocity: int v^2 e^(-v^2/2s^2) / int v e^(-v^2/2s^2), s^2 = kT/m."""
    p = params(wall_temperature_k=350.0)
    s = math.sqrt(K_B * 350.0 / (0.10203 / N_A))
    num = integrate.quad(lambda v: v * v * math.exp(-v * v / (2 * s * s)), 0, 20 * s)[0]
    den = integrate.quad(lambda v: v * math.exp(-v * v / (2 * s * s)), 0, 20 * s)[0]
    assert p.reemission_velocity_m_s == pytest.approx(num / den, rel=1e-10)


def oblique_plate(alpha: float, azimuth: float, theta_off: float):
    """A small plate off the plume axis, hit at incidence alpha; returns centre, normal, ray."""
    axis = np.array([0.0, 0.0, 1.0])
    ray = np.array([math.sin(theta_off), 0.0, math.cos(theta_off)])
    # A unit vector perpendicular to the ray, rotated by `azimuth` about it.
    t1 = unit(np.cross(ray, [0.0, 1.0, 0.0]))
    t2 = np.cross(ray, t1)
    tang = math.cos(azimuth) * t1 + math.sin(azimuth) * t2
    normal = -math.cos(alpha) * ray + math.sin(alpha) * tang
    return 2.5 * ray, normal, ray, axis


incidence = st.floats(0.0, math.radians(85.0))
azimuths = st.floats(0.0, 2 * math.pi)
off_axis = st.floats(0.0, math.radians(60.0))


@settings(max_examples=40, deadline=None)
@given(alpha=incidence, azimuth=azimuths, theta_off=off_axis)
def test_all_specular_plate_feels_mirror_momentum_change_and_no_shear(alpha, azimuth, theta_off):
    """sigma_n = sigma_t = 0: each molecule's velocity is mirrored, F = mdot_A u (e - e'),
    e' = e - 2 (e.n) n, i.e. F_n = 2 rho u^2 cos^2(alpha) A along -n, no shear."""
    p = params(sigma_normal=0.0, sigma_tangential=0.0)
    centre, normal, ray, axis = oblique_plate(alpha, azimuth, theta_off)
    area = 1e-3
    fn, fs = plume.impingement_forces(centre[None], normal[None], np.array([area]), np.zeros(3), axis, 0.4, p)
    rho = plume.source_flow(centre[None], np.zeros(3), axis, 0.4, p)[0][0]
    u = p.limit_velocity_m_s
    mdot_a = rho * u * math.cos(alpha) * area
    mirrored = ray - 2 * (ray @ normal) * normal
    np.testing.assert_allclose(fn[0] + fs[0], mdot_a * u * (ray - mirrored), atol=1e-15, rtol=1e-9)
    assert np.linalg.norm(fn[0]) == pytest.approx(2 * rho * u ** 2 * math.cos(alpha) ** 2 * area, rel=1e-9)
    assert np.linalg.norm(fs[0]) <= 1e-15


@settings(max_examples=40, deadline=None)
@given(alpha=incidence, azimuth=azimuths, theta_off=off_axis)
def test_all_diffuse_plate_absorbs_incident_momentum_and_recoils_normally(alpha, azimuth, theta_off):
    """sigma_n = sigma_t = 1: incident momentum absorbed, re-emitted gas recoils along -n:
    F = mdot_A u e - mdot_A v_w n; F_n = rho u^2 cos^2 A + rho u cos v_w A, F_t = rho u^2 cos sin A."""
    p = params(sigma_normal=1.0, sigma_tangential=1.0)
    centre, normal, ray, axis = oblique_plate(alpha, azimuth, theta_off)
    area = 1e-3
    fn, fs = plume.impingement_forces(centre[None], normal[None], np.array([area]), np.zeros(3), axis, 0.4, p)
    rho = plume.source_flow(centre[None], np.zeros(3), axis, 0.4, p)[0][0]
    u, v_w = p.limit_velocity_m_s, p.reemission_velocity_m_s
    ca, sa = math.cos(alpha), math.sin(alpha)
    mdot_a = rho * u * ca * area
    np.testing.assert_allclose(fn[0] + fs[0], mdot_a * u * ray - mdot_a * v_w * normal, atol=1e-15, rtol=1e-9)
    assert np.linalg.norm(fn[0]) == pytest.approx(rho * u * ca * area * (u * ca + v_w), rel=1e-9)
    assert np.linalg.norm(fs[0]) == pytest.approx(rho * u ** 2 * ca * sa * area, rel=1e-9, abs=1e-18)


@settings(max_examples=40, deadline=None)
@given(alpha=incidence, azimuth=azimuths, theta_off=off_axis,
       s_n=st.floats(0.0, 1.0), s_t=st.floats(0.0, 1.0), s_t2=st.floats(0.0, 1.0))
def test_normal_and_tangential_coefficients_act_independently(alpha, azimuth, theta_off, s_n, s_t, s_t2):
    """Fig. 12: sigma_n sets only the pressure, sigma_t only the shear; pressure pushes into the plate."""
    centre, normal, ray, axis = oblique_plate(alpha, azimuth, theta_off)
    args = (centre[None], normal[None], np.array([1e-3]), np.zeros(3), axis, 0.4)
    fn1, fs1 = plume.impingement_forces(*args, params(sigma_normal=s_n, sigma_tangential=s_t))
    fn2, fs2 = plume.impingement_forces(*args, params(sigma_normal=s_n, sigma_tangential=s_t2))
    scale = np.linalg.norm(fn1[0])           # the pressure force, never zero here
    np.testing.assert_allclose(fn1, fn2, rtol=1e-12, atol=0)
    np.testing.assert_allclose(fs1 * s_t2, fs2 * s_t, rtol=1e-9, atol=1e-12 * scale)
    assert fn1[0] @ normal < 0
    assert abs(fs1[0] @ normal) <= 1e-12 * scale
    assert fs1[0] @ ray >= -1e-12 * scale


def test_plate_facing_away_from_nozzle_gets_nothing():
    p = params()
    centre, normal, _, axis = oblique_plate(math.radians(30), 0.7, math.radians(20))
    fn, fs = plume.impingement_forces(centre[None], -normal[None], np.array([1.0]), np.zeros(3), axis, 0.4, p)
    assert not fn.any() and not fs.any()
    # Edge-on (grazing) too.
    edge = unit(np.cross(centre, [0, 1, 0]))
    fn, fs = plume.impingement_forces(centre[None], edge[None], np.array([1.0]), np.zeros(3), axis, 0.4, p)
    assert not fn.any() and not fs.any()


def test_two_sided_membrane_is_struck_on_whichever_face_sees_the_nozzle():
    p = params()
    centre, normal, _, axis = oblique_plate(math.radians(40), 1.1, math.radians(15))
    args = (centre[None], None, np.array([0.01]), np.zeros(3), axis, 0.4, p)
    front = plume.impingement_forces(args[0], normal[None], *args[2:])
    back = plume.impingement_forces(args[0], -normal[None], *args[2:], two_sided=True)
    np.testing.assert_allclose(back[0], front[0], rtol=1e-14)
    np.testing.assert_allclose(back[1], front[1], rtol=1e-14)
    assert np.linalg.norm(front[0]) > 0


def test_cosine_plume_does_not_reach_behind_the_nozzle_plane():
    p = params()
    axis = np.array([0.0, 0.0, 1.0])
    centre = np.array([[1.0, 0.0, -0.5]])         # 117 degrees off the axis
    fn, fs = plume.impingement_forces(centre, np.array([[-1.0, 0.0, 0.0]]), np.array([1.0]),
                                      np.zeros(3), axis, 0.4, p)
    assert not fn.any() and not fs.any()


def test_main_body_shadows_the_sail_behind_it():
    nozzle = np.array([0.8, 0.0, 0.4])      # on the rim of the top face
    pts = np.array([[-5.0, 0.0, 0.0],       # across the body: line passes through it
                    [5.0, -3.0, 0.0],       # outward, clear
                    [0.8, -5.0, -2.5],      # along the plume axis (0, -0.87, -0.5): clear
                    [0.0, 0.0, 0.39]])      # inside the top face
    shadow = plume.shadowed_by_cylinder(pts, nozzle, 0.8, 0.8)
    assert shadow.tolist() == [True, False, False, True]


def test_nozzle_on_convex_body_surface_does_not_load_the_body():
    """Every other point of a convex body lies behind the tangent plane at the nozzle, so the
    outward-facing panels never face the nozzle: plume force on a plain cylinder is zero."""
    p = params(cosine_exponent=0.0)          # widest forward profile
    panels = plume.cylinder_panels(0.8, 0.8, 72, 16, 8)
    for nozzle, axis in [((0.8, 0.0, 0.4), (0.0, -0.866, -0.5)), ((0.0, 0.8, 0.0), (1.0, 0.0, 0.0))]:
        f, t = plume.body_plume_load(*panels, np.array(nozzle), unit(axis), 0.4, p, np.zeros(3))
        assert not f.any() and not t.any()
    # On a standoff, facing back along the body, the plume does load it.
    f, _ = plume.body_plume_load(*panels, np.array([1.0, 0.0, 0.6]), unit([-0.3, 0.0, -1.0]), 0.4,
                                 p, np.zeros(3))
    assert np.linalg.norm(f) > 0


# ---- bookkeeping ------------------------------------------------------------------


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1))
def test_particle_forces_sum_to_triangle_forces_with_the_same_torque(seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(30, 3)) * 4
    tris = np.array([rng.choice(30, 3, replace=False) for _ in range(50)])
    centres, _, _ = plume.triangle_elements(x, tris)
    f_tri = rng.normal(size=(50, 3))
    f_par = plume.distribute_to_particles(tris, f_tri, 30)
    about = rng.normal(size=3)
    ft, tt = plume.resultant(centres, f_tri, about)
    fp, tp = plume.resultant(x, f_par, about)
    np.testing.assert_allclose(fp, ft, atol=1e-12)
    np.testing.assert_allclose(tp, tt, atol=1e-10)
    # ...and the resultant torque is the explicit sum of r x F.
    explicit = sum(np.cross(x[i] - about, f_par[i]) for i in range(30))
    np.testing.assert_allclose(tp, explicit, atol=1e-10)


def test_sail_particle_forces_carry_the_whole_plume_load_on_the_mesh():
    p = params()
    x, tris = disc_mesh(2.0, 1.5, 30, 60)
    nozzle, axis = np.zeros(3), np.array([0, 0, 1.0])
    fp = plume.sail_particle_forces(x, tris, nozzle, axis, 0.4, p)
    c, n, a = plume.triangle_elements(x, tris)
    fn, fs = plume.impingement_forces(c, n, a, nozzle, axis, 0.4, p, two_sided=True)
    scale = np.linalg.norm((fn + fs).sum(axis=0))
    np.testing.assert_allclose(fp.sum(axis=0), (fn + fs).sum(axis=0), rtol=1e-12, atol=1e-14 * scale)
    about = np.array([0.3, -0.2, 0.1])
    np.testing.assert_allclose(plume.resultant(x, fp, about)[1], plume.resultant(c, fn + fs, about)[1],
                               atol=1e-14 * scale)


def test_closed_body_surface_feels_no_net_force_or_torque_from_uniform_pressure():
    r, h = 0.8, 0.8
    c, n, a = plume.cylinder_panels(r, h, 36, 8, 4)
    assert a.sum() == pytest.approx(2 * math.pi * r * h + 2 * math.pi * r * r, rel=1e-12)
    f, t = plume.resultant(c, -n * a[:, None], np.array([0.1, 0.2, 0.3]))
    assert np.abs(f).max() < 1e-12 and np.abs(t).max() < 1e-12
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)


def test_opposed_spin_thrusters_give_pure_torque_of_twice_thrust_times_lever():
    pos = np.array([[0.8, 0.0, 0.4], [-0.8, 0.0, 0.4]])
    dirs = np.array([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]])     # exhausts opposite: reactions +Y at +X, -Y at -X
    f, t = plume.thruster_reaction(pos, dirs, np.array([0.4, 0.4]), np.array([0.0, 0.0, 0.4]))
    np.testing.assert_allclose(f, 0, atol=1e-15)
    np.testing.assert_allclose(t, [0.0, 0.0, 2 * 0.4 * 0.8], atol=1e-15)


class _Thruster:
    def __init__(self, position_m, direction, thrust_n):
        self.position_m, self.direction, self.thrust_n = position_m, direction, thrust_n


def test_firing_summary_rows_add_up_and_plume_off_leaves_reaction_only():
    p = params()
    x, tris = disc_mesh(6.0, -0.6, 20, 48)            # a sail below the body's top face
    panels = plume.cylinder_panels(0.8, 0.8)
    firing = [_Thruster((0.8, 0.0, 0.4), (0.0, -0.8660254037844387, -0.5), 0.4),
              _Thruster((0.8, 0.0, 0.4), (0.0, 0.8660254037844387, -0.5), 0.4)]
    com = np.array([0.0, 0.0, 0.05])
    on = plume.firing_summary(firing, x, tris, panels, com, p, body_radius_m=0.8, body_height_m=0.8)
    off = plume.firing_summary(firing, x, tris, panels, com, p, plume=False)
    assert list(on.columns) == list(plume.SUMMARY_COLUMNS)
    np.testing.assert_allclose(on.loc["total"], on.loc[["reaction", "plume_on_body", "plume_on_sail"]].sum(),
                               atol=1e-15)
    np.testing.assert_allclose(on.loc["reaction"], off.loc["reaction"], rtol=1e-15)
    assert not off.loc["plume_on_sail"].any() and not off.loc["plume_on_body"].any()
    # Reactions of 1 and 2: +Z force 2 * 0.4 * 0.5 at x = 0.8, torque about -Y.
    assert on.loc["reaction", "force_z_n"] == pytest.approx(0.4, rel=1e-12)
    assert on.loc["reaction", "torque_y_n_m"] == pytest.approx(-0.4 * 0.8, rel=1e-12)
    # The plume strikes the sail below, pushing it away from the nozzles (-Z), against the reaction.
    assert on.loc["plume_on_sail", "force_z_n"] < 0
    assert on.loc["plume_on_sail", "force_z_n"] > -0.4 * 2     # cannot exceed (2 - s_n + ...) thrust


# ---- configuration and schedule ---------------------------------------------------


def table(**kw):
    base = dict(gas="HFC-134a", molar_mass_kg_mol=0.10203, heat_capacity_ratio=1.11,
                stagnation_temperature_k=293.0, wall_temperature_k=300.0, profile="cosine_power",
                cosine_exponent=10.0, sigma_normal=0.9, sigma_tangential=0.9)
    base.update(kw)
    return {k: v for k, v in base.items() if v is not None}


def test_plume_table_builds_parameters():
    p = PlumeParams.from_mapping(table())
    assert p.sigma_normal == 0.9 and p.cosine_exponent == 10.0 and p.gas == "HFC-134a"
    s = PlumeParams.from_mapping(table(profile="simons", cosine_exponent=None, simons_limit_angle_deg=100.0))
    assert s.simons_limit_angle_rad == pytest.approx(math.radians(100.0))


@pytest.mark.parametrize("key,value", [
    ("sigma_normal", 1.2), ("sigma_normal", -0.1), ("sigma_tangential", 1.5), ("sigma_tangential", -1e-9),
    ("heat_capacity_ratio", 1.0), ("wall_temperature_k", -5.0), ("molar_mass_kg_mol", 0.0),
    ("cosine_exponent", -1.0), ("profile", "gaussian"), ("sigma_normal", "high"), ("sigma_normal", True),
    ("colour", "red"),
])
def test_bad_plume_table_rejected_naming_the_key(key, value):
    with pytest.raises(InputError, match=rf"^cfg.toml: plume\.{key}: "):
        PlumeParams.from_mapping(table(**{key: value}), source="cfg.toml")


def test_missing_reflection_coefficient_rejected():
    with pytest.raises(InputError, match=r"plume\.sigma_tangential: missing"):
        PlumeParams.from_mapping(table(sigma_tangential=None))


def test_simons_limit_angle_out_of_range_rejected():
    with pytest.raises(InputError, match=r"plume\.simons_limit_angle_deg"):
        PlumeParams.from_mapping(table(profile="simons", cosine_exponent=None, simons_limit_angle_deg=200.0))


def test_pulse_train_fires_its_group_only_inside_pulses():
    train = PulseTrain.from_mapping(dict(group=[3, 4], start_s=100.0, duration_s=2.0,
                                         period_s=1 / 0.0247, count=5))
    period = 1 / 0.0247
    assert plume.firing_thrusters(99.999, [train]) == frozenset()
    assert plume.firing_thrusters(100.0, [train]) == {3, 4}
    assert plume.firing_thrusters(101.999, [train]) == {3, 4}
    assert plume.firing_thrusters(102.0, [train]) == frozenset()
    assert plume.firing_thrusters(100.0 + 3 * period, [train]) == {3, 4}
    assert plume.firing_thrusters(100.0 + 4 * period + 1.0, [train]) == {3, 4}
    assert plume.firing_thrusters(100.0 + 5 * period + 1.0, [train]) == frozenset()
    assert train.end_s == pytest.approx(100.0 + 4 * period + 2.0)
    spin = PulseTrain((1, 3), 0.0, 10.0, 0.0, 1)
    assert plume.firing_thrusters(5.0, [train, spin]) == {1, 3}


@pytest.mark.parametrize("key,value", [("duration_s", 0.0), ("period_s", 1.0), ("count", 0),
                                       ("group", []), ("group", [3, 3]), ("start_s", float("nan"))])
def test_bad_pulse_train_rejected_naming_the_key(key, value):
    data = dict(group=[3, 4], start_s=0.0, duration_s=2.0, period_s=40.0, count=3)
    data[key] = value
    with pytest.raises(InputError, match=rf"pulses\.{key}: "):
        PulseTrain.from_mapping(data)
