"""The spacecraft config and the mass model: schema, validation, closed-form inertias."""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from spinsail.core.errors import InputError
from spinsail.sim import fmm
from spinsail.sim.config import load_config, spacecraft_from_mapping
from spinsail.sim.mass import mass_properties, polar_region_nodes, sail_moments

IKAROS = Path(__file__).resolve().parents[1] / "sim" / "configs" / "ikaros.toml"


@pytest.fixture(scope="module")
def ikaros_doc() -> dict:
    with IKAROS.open("rb") as fh:
        return tomllib.load(fh)


def _craft(doc: dict, **edits):
    """A Spacecraft from ``doc`` with dotted-key edits, e.g. ``{"sail.tip_mass_kg": 0}``."""
    d = copy.deepcopy(doc)
    for key, value in edits.items():
        *path, last = key.split(".")
        node = d
        for part in path:
            node = node[int(part)] if part.isdigit() else node[part]
        if value is _DELETE:
            del node[last]
        else:
            node[last] = value
    return spacecraft_from_mapping(d, source="test.toml")


_DELETE = object()


# ---- schema and validation ----------------------------------------------------


def test_ikaros_config_is_one_frozen_object():
    craft = load_config(IKAROS)
    assert craft.name == "IKAROS"
    assert craft.sail.diagonal_m == 20.0 and craft.sail.tip_mass_kg == 0.5  # section 2.1
    assert craft.body.radius_m == 0.8 and craft.spin_rate_hz == 0.0417
    assert [t.id for t in craft.thrusters] == [1, 2, 3, 4]
    with pytest.raises(dataclasses.FrozenInstanceError):
        craft.spin_rate_hz = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        craft.sail.patches[0].area_m2 = 1.0


def test_every_ikaros_value_cites_the_paper_or_says_assumed():
    """Each physical value has, on its line or in the comment block right above, a
    citation of the paper's section or the word "assumed"."""
    lines = IKAROS.read_text(encoding="utf-8").splitlines()
    exempt = {"name", "kind", "id", "copies"}
    thruster_geometry = {"position_m", "direction"}
    header = "\n".join(lines)
    assert re.search(r"Positions, cant and thrust are assumed", header)
    for i, line in enumerate(lines):
        m = re.match(r"\s*([a-z_0-9]+)\s*=", line)
        if not m or m.group(1) in exempt or m.group(1) in thruster_geometry:
            continue
        comments = [line.partition("#")[2]]
        j = i - 1
        while j >= 0 and lines[j].lstrip().startswith("#"):
            comments.append(lines[j])
            j -= 1
        text = " ".join(comments)
        assert re.search(r"section \d|assumed", text), f"ikaros.toml line {i + 1}: {line.strip()!r}"


def test_thruster_pairs_give_the_torques_of_section_3_2():
    """Spin up 1+3, spin down 2+4, reorientation 1+2 or 3+4 (no spin torque)."""
    craft = load_config(IKAROS)

    def torque(*ids):
        return sum(np.cross(craft.thruster(i).position_m, craft.thruster(i).force_on_craft_n) for i in ids)

    assert torque(1, 3)[2] > 0 and np.allclose(torque(1, 3)[:2], 0, atol=1e-12)
    assert torque(2, 4)[2] < 0 and np.allclose(torque(2, 4)[:2], 0, atol=1e-12)
    for pair in ((1, 2), (3, 4)):
        tau = torque(*pair)
        assert abs(tau[2]) < 1e-12 and np.linalg.norm(tau[:2]) > 0
    assert np.allclose(torque(1, 2), -torque(3, 4))


@pytest.mark.parametrize(
    "edits, key",
    [
        ({"thrusters.0.position_m": [0.1, 0.0, 0.0]}, "thrusters[0].position_m"),
        ({"thrusters.2.thrust_n": -0.4}, "thrusters[2].thrust_n"),
        ({"thrusters.1.direction": [0.0, 1.0, 1.0]}, "thrusters[1].direction"),
        ({"thrusters.3.id": 7}, "thrusters[3].id"),
        ({"thrusters.3.id": 1}, "thrusters"),
        ({"body.mass_kg": -90.0}, "body.mass_kg"),
        ({"body.mass_kg": _DELETE}, "body.mass_kg"),
        ({"body.ix_kg_m2": 20.0}, "body.iz_kg_m2"),
        ({"sail.thickness_m": "thin"}, "sail.thickness_m"),
        ({"sail.poisson_ratio": 0.6}, "sail.poisson_ratio"),
        ({"sail.attachment_radius_m": 0.5}, "sail.attachment_radius_m"),
        ({"sail.attachment_radius_m": 7.5}, "sail.attachment_radius_m"),
        ({"sail.patches.0.kind": "antenna"}, "sail.patches[0].kind"),
        ({"sail.patches.1.radial_span_m": [6.8, 7.2]}, "sail.patches[1].radial_span_m"),
        ({"sail.patches.0.radial_span_m": [1.0, 6.0]}, "sail.patches[0].radial_span_m"),
        ({"tether.count": 2.5}, "tether.count"),
        ({"spin.rate_hz": 0.0}, "spin.rate_hz"),
        ({"spin.rpm": 2.5}, "spin.rpm"),
    ],
)
def test_bad_config_rejected_naming_the_key(ikaros_doc, edits, key):
    with pytest.raises(InputError) as exc:
        _craft(ikaros_doc, **edits)
    msg = str(exc.value)
    assert msg.startswith("test.toml: ") and key in msg and "\n" not in msg


def test_bad_config_file_names_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n", encoding="utf-8")
    with pytest.raises(InputError, match="bad.toml: not valid TOML"):
        load_config(bad)
    with pytest.raises(InputError, match="no such config file"):
        load_config(tmp_path / "missing.toml")


def test_plume_table_is_kept_read_only_for_the_plume_model(ikaros_doc):
    craft = _craft(ikaros_doc, plume={**ikaros_doc["plume"], "sigma_normal": 0.9})
    assert craft.plume["sigma_normal"] == 0.9
    with pytest.raises(TypeError):
        craft.plume["sigma_normal"] = 0.4
    # a [plume] table the plume model cannot use is refused when the config is read
    with pytest.raises(InputError, match="plume.sigma_normal"):
        _craft(ikaros_doc, plume={**ikaros_doc["plume"], "sigma_normal": "high"})
    # IKAROS's own [plume] table is read-only too, and is what the plume model is built from
    ikaros_plume = load_config(IKAROS).plume
    with pytest.raises(TypeError):
        ikaros_plume["sigma_normal"] = 0.5
    from spinsail.sim.plume import PlumeParams

    assert 0.0 <= PlumeParams.from_mapping(ikaros_plume, source=str(IKAROS)).sigma_normal <= 1.0


# ---- mass model: closed forms --------------------------------------------------


def test_uniform_annulus_inertia_matches_closed_form():
    ra, rb, sigma = 1.3, 7.0, 0.0213
    x, y, dm = polar_region_nodes(ra, lambda th: np.full_like(th, rb), np.linspace(0, 2 * np.pi, 9), sigma)
    m = sail_moments(x, y, dm, ra)
    two_pi_s = 2 * math.pi * sigma
    # integrals of r^k (r dr) from ra to rb
    p = {k: (rb ** (k + 2) - ra ** (k + 2)) / (k + 2) for k in range(3)}
    assert m.mass_kg == pytest.approx(two_pi_s * p[0], rel=1e-13)
    assert m.i1 == pytest.approx(two_pi_s * p[2], rel=1e-13)  # eq. (5)
    assert m.i2 == pytest.approx(two_pi_s * (p[2] - ra * p[1]), rel=1e-13)  # eq. (6)
    assert m.i3 == pytest.approx(two_pi_s * (p[2] - 2 * ra * p[1] + ra * ra * p[0]), rel=1e-13)
    assert m.ixx == pytest.approx(m.i1 / 2, rel=1e-13) and m.iyy == pytest.approx(m.i1 / 2, rel=1e-13)


@pytest.mark.parametrize("corner_deg", [0.0, 30.0])
def test_square_membrane_with_hole_matches_closed_form(ikaros_doc, corner_deg):
    """Square of side L minus a disc of radius ra: the integrals of r^0, r^1, r^2 dA have
    closed forms, the r^1 one being (4/3)(L/2)^3 (sqrt 2 + ln(1 + sqrt 2))."""
    craft = _craft(ikaros_doc, **{"sail.corner_azimuth_deg": corner_deg,  # patches turn with the square
                                  "sail.patches.0.azimuth_deg": 45.0 + corner_deg,
                                  "sail.patches.1.azimuth_deg": 45.0 + corner_deg})
    mp = mass_properties(craft)
    sail = craft.sail
    half, ra, s = sail.side_m / 2, sail.attachment_radius_m, sail.areal_density_kg_m2
    sq = {0: sail.side_m**2, 1: 4 * half**3 / 3 * (math.sqrt(2) + math.log(1 + math.sqrt(2))),
          2: sail.side_m**4 / 6}
    hole = {k: 2 * math.pi * ra ** (k + 2) / (k + 2) for k in range(3)}
    mom = {k: s * (sq[k] - hole[k]) for k in range(3)}
    assert mp.membrane.mass_kg == pytest.approx(mom[0], rel=1e-12)
    assert mp.membrane.i1 == pytest.approx(mom[2], rel=1e-12)
    assert mp.membrane.i2 == pytest.approx(mom[2] - ra * mom[1], rel=1e-12)
    assert mp.membrane.i3 == pytest.approx(mom[2] - 2 * ra * mom[1] + ra * ra * mom[0], rel=1e-12)


def test_tip_masses_add_m_r2_and_m_r_r_minus_ra(ikaros_doc):
    craft = _craft(ikaros_doc, **{"sail.tip_mass_kg": 0.7})
    mp = mass_properties(craft)
    r, ra, m = craft.sail.half_diagonal_m, craft.sail.attachment_radius_m, 0.7
    assert mp.tip_masses.i1 == pytest.approx(4 * m * r * r, rel=1e-14)
    assert mp.tip_masses.i2 == pytest.approx(4 * m * r * (r - ra), rel=1e-14)
    assert mp.tip_masses.i3 == pytest.approx(4 * m * (r - ra) ** 2, rel=1e-14)
    # Point masses at one radius: the paper's flap inertia I2^2/I1 is exact.
    assert mp.tip_masses.i3 == pytest.approx(mp.tip_masses.i2**2 / mp.tip_masses.i1, rel=1e-14)
    # Inertias add: the sail is the sum of its parts.
    parts = mp.membrane + mp.patches + mp.tip_masses
    assert (mp.i1, mp.i2, mp.i3) == pytest.approx((parts.i1, parts.i2, parts.i3), rel=1e-14)


def test_rectangular_patch_inertia_matches_closed_form(ikaros_doc):
    """A rectangle [r0, r1] x [-w/2, w/2] off the axis: integral of r^2 dA = w (r1^3 - r0^3)/3 + (r1 - r0) w^3/12."""
    craft = load_config(IKAROS)
    mp = mass_properties(craft)
    want = 0.0
    for p in craft.sail.patches:
        (r0, r1), w = p.radial_span_m, p.width_m
        want += p.copies * p.areal_density_kg_m2 * (w * (r1**3 - r0**3) / 3 + (r1 - r0) * w**3 / 12)
    assert mp.patches.i1 == pytest.approx(want, rel=1e-13)
    assert mp.patches.mass_kg == pytest.approx(sum(p.copies * p.mass_kg for p in craft.sail.patches), rel=1e-13)


def test_tethers_belong_to_the_hub_as_uniform_rods():
    craft = load_config(IKAROS)
    mp = mass_properties(craft)
    r0, r1, n, m = craft.body.radius_m, craft.sail.attachment_radius_m, craft.tether.count, craft.tether.mass_kg
    r = np.linspace(r0, r1, 200001)
    rod_iz = n * m / (r1 - r0) * np.trapezoid(r * r, r)
    assert mp.iz - mp.body_iz == pytest.approx(rod_iz, rel=1e-9)
    assert mp.ix - mp.body_ix == pytest.approx(rod_iz / 2, rel=1e-9)  # planar, 4-fold symmetric


def test_exact_flap_inertia_bounded_by_paper_form_and_i2():
    """Cauchy-Schwarz: I2^2/I1 <= I3, and r - ra <= r: I3 <= I2; strict for a spread-out sail."""
    mp = mass_properties(load_config(IKAROS))
    assert mp.i2**2 / mp.i1 < mp.i3 < mp.i2


def test_non_axisymmetric_sail_rejected_for_the_fmm(ikaros_doc):
    craft = _craft(ikaros_doc, **{"sail.patches.0.copies": 2})
    with pytest.raises(InputError, match="axisymmetric"):
        mass_properties(craft)


def test_ikaros_mass_model_gives_paper_i2_over_i1_and_table2_body_ratios():
    """Section 2.2: I2/I1 = 0.78 for IKAROS; the body ratios are the Table 2 fit's."""
    mp = mass_properties(load_config(IKAROS))
    fit = fmm.fit_table2()
    assert mp.i2_over_i1 == pytest.approx(0.78, abs=5e-6)
    assert mp.nsc == pytest.approx(fit.nsc, rel=1e-5)
    assert mp.i1_over_ix == pytest.approx(fit.i1_over_ix, rel=1e-5)
    # and so the config's FMM reproduces the IKAROS row of Table 2 to its printed digits
    b = fmm.modes(fmm.params_from_mass(mp)).as_tuple()
    assert [round(v, 3 - 1 - int(math.floor(math.log10(v)))) for v in b] == [0.884, 1.50, 1.99]


def test_a_bare_name_is_the_installed_config_from_any_folder(tmp_path, monkeypatch):
    from spinsail.sim.config import bundled_configs

    monkeypatch.chdir(tmp_path)
    assert "ikaros" in bundled_configs() and "mpm_scenarios" not in bundled_configs()
    assert load_config("ikaros").name == "IKAROS"
    with pytest.raises(InputError, match=r"nope: no such file, nor a config installed with spinsail \(ikaros\)"):
        load_config("nope")
    (tmp_path / "ikaros").write_text("not toml [")  # a file of that name is the file, not the bundled config
    with pytest.raises(InputError):
        load_config("ikaros")
