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
