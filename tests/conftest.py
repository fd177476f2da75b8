import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")

import numpy as np
import pytest


@pytest.fixture(autouse=True)
def _figures_to_tmp(tmp_path, monkeypatch):
    """No test writes into the repository's figures/ folder."""
    monkeypatch.setenv("DEBURR_LAB_FIGURES", str(tmp_path / "figures"))


@pytest.fixture
def rng():
    return np.random.default_rng(20221)


def _edge_with_ghost(rng, ghost_points=800, face2_points=600):
    """A 45-degree chamfer edge at x = 10 and a tilted multipath ghost line 1-2 mm under the top face
    that holds more points than the chamfer face (plain sequential RANSAC picks the ghost)."""
    x1 = np.linspace(-16, 10, 2600)
    x2 = np.linspace(10, 16, face2_points + 1)[1:]
    xg = rng.uniform(-10, 0, ghost_points)
    top = np.column_stack((x1, np.zeros_like(x1)))
    chamfer = np.column_stack((x2, -(x2 - 10.0)))
    ghost = np.column_stack((xg, -1.0 + 0.1 * xg))
    pts = np.concatenate([top, chamfer, ghost])
    pts[:, 1] += rng.normal(0, 0.004, pts.shape[0])
    is_ghost = np.r_[np.zeros(len(top) + len(chamfer), bool), np.ones(len(ghost), bool)]
    return pts, is_ghost


@pytest.fixture
def edge_with_ghost():
    """``f(rng, ghost_points=800, face2_points=600) -> (points, is_ghost)``: a chamfer edge with a
    multipath ghost line under its top face (tests of the corner fit's guards)."""
    return _edge_with_ghost
