"""Fixtures shared by the MPM test modules: the IKAROS craft and its sail geometry."""

from __future__ import annotations

from pathlib import Path

import pytest

from spinsail.sim.config import load_config
from spinsail.sim.mpm.scenario import geometry_from_spacecraft

IKAROS_CONFIG = Path(__file__).resolve().parents[1] / "sim" / "configs" / "ikaros.toml"


@pytest.fixture(scope="module")
def craft():
    """The IKAROS spacecraft config."""
    return load_config(IKAROS_CONFIG)


@pytest.fixture(scope="module")
def geom(craft):
    """The MPM's sail geometry of that craft."""
    return geometry_from_spacecraft(craft)
