"""Multi-level profiles (issue 13 req. 5): epsilon on the fitted face's inliers, and a second
level reported as "model does not fit" instead of a burr over a third of the profile.

Known answers: seeded step profiles with the levels, the noise and the planted burrs given here;
the independent world generator's ``step``/``plate`` shapes (``tests/world``).
"""
import json

import numpy as np
import pytest

from deburr_lab.burrs import LEVEL_SHARE, find_burrs, second_levels
from deburr_lab.cli import main as cli_main
from deburr_lab.engine import process_profile, run_scan
from deburr_lab.engine.serialize import failure_summary
from deburr_lab.errors import DataError
from deburr_lab.io.scan import Scan
from tests.world import make_profile

SIGMA = 0.005


def _step(rng, high=0.4, offset=2.0, burr=(5.0, 0.4, 0.15), n=3000):
    """A flat face at z = 0 and a level ``offset`` mm up on the first ``high`` of the points,
    a ``burr`` (centre, width, height) on the lower face; noise SIGMA."""
    rng = np.random.default_rng(rng)
    x = np.linspace(-15.0, 15.0, n)
    z = rng.normal(0.0, SIGMA, n)
    z[: int(high * n)] += offset
    c, w, h = burr
    u = 2.0 * (x - c) / w
    z += np.where(np.abs(u) < 1.0, h * (1.0 - u ** 2), 0.0)
    return x, z


def test_epsilon_stays_three_sigma_on_the_fitted_level():
    """The burr stage on a line fitted to the lower face (its inliers): eps ~ 3 sigma (not mm), the
    planted burr found on that face."""
    x, z = _step(0)
    inl = np.abs(z) < 5 * SIGMA                         # the lower face's points
    found = find_burrs(z[None], x[None], np.array([x.size]), inl[None], "auto")
    assert 2.5 * SIGMA < found.eps[0] < 3.5 * SIGMA
    seg = found.segment_list(0)
    assert any(4.8 < s.x_start < 5.0 and 5.0 < s.x_end < 5.2 for s in seg)
    # and the step is one level, the reason naming its share and height
    why = second_levels(found, z[None])
    assert list(why) == [0]
    assert why[0].startswith("model does not fit: a second level above the fitted surface (")
    assert "at 2 mm)" in why[0]


def test_step_with_line_is_model_does_not_fit():
    """Through the engine: the line fits the 60 % face, the 40 % level above is not 1,200 burr
    points but the profile's failure."""
    x, z = _step(1)
    with pytest.raises(DataError, match="model does not fit: a second level"):
        process_profile(x, z, model="line", rng=0)


def test_step_down_keeps_the_fit_and_its_burr():
    """A level below the fitted face is below the surface (never a burr): the profile keeps its
    fit, eps ~ 3 sigma and the planted burr."""
    x, z = _step(2, offset=-2.0, high=0.4)
    r = process_profile(x, z, model="line", rng=0)
    assert 2.5 * SIGMA < r.burrs.eps < 3.5 * SIGMA
    assert [(round(s.x_start, 1), round(s.x_end, 1)) for s in r.burrs.segments] == [(4.8, 5.2)]


def test_a_wide_burr_is_not_a_level():
    """A single bump (heights from 0 to its top) on 6 % of the points stays a burr, and so does a
    flat-topped one on 10 %."""
    x, z = _step(3, high=0.0, burr=(0.0, 1.8, 0.3))
    r = process_profile(x, z, model="line", rng=0)
    assert len(r.burrs.segments) == 1 and r.burrs.mask.sum() > 0.05 * x.size
    x, z = _step(4, high=0.0, burr=(0.0, 1.0, 0.0))
    z[(x > -1.5) & (x < 1.5)] += 0.4
    r = process_profile(x, z, model="line", rng=0)
    assert len(r.burrs.segments) == 1 and r.burrs.mask.sum() > 0.09 * x.size
    assert LEVEL_SHARE > 0.1


def test_scan_counts_the_level_failures_and_the_npz_names_them(tmp_path):
    """``run_scan`` and ``deburr-lab scan``: step profiles fail with the reason (NPZ ``reason``,
    the stderr summary line); the flat ones are fitted."""
    rows = [_step(k, high=0.4 if k % 2 else 0.0) for k in range(6)]
    x = np.array([r[0] for r in rows])
    z = np.array([r[1] for r in rows])
    scan = Scan(x=x, z=z, valid=np.ones_like(z, bool), y=np.arange(6.0),
                ids=np.arange(6), counts=np.full(6, x.shape[1]), source="steps.npz", meta={})
    res = run_scan(scan, model="line", rng=0)
    assert res.ok.tolist() == [True, False, True, False, True, False]
    assert failure_summary(res) == ("3 of 6 profiles not fitted (model does not fit: a second "
                                    "level above the fitted surface)")
    src, npz, js = tmp_path / "steps.npz", tmp_path / "out.npz", tmp_path / "out.json"
    np.savez(src, x=x, z=z, y=np.arange(6.0))
    assert cli_main(["scan", str(src), "--model", "line", "--npz", str(npz)]) == 0
    assert cli_main(["scan", str(src), "--model", "line", "--json", str(js)]) == 0
    with np.load(npz) as f:
        reasons = f["reason"].tolist()
    assert [r.startswith("model does not fit") for r in reasons] == [False, True] * 3
    doc = json.loads(js.read_text())
    assert [p.get("error", "").startswith("model does not fit") for p in doc["profiles"]] == \
        [False, True] * 3
    assert [len(p["burrs"]) for p in doc["profiles"]] == [1, 0] * 3


@pytest.mark.parametrize("shape", ["step", "plate"])
def test_world_levels_never_become_thousand_point_burrs(shape):
    """The independent generator's multi-level faces with ``line``: every profile either fails
    with "model does not fit" or keeps eps ~ 3 sigma of its noise and under 8 % of its points
    as burr (seeded; measured: step 5 of 12 fail, plate 4 of 12, none above 5 %)."""
    n_level = 0
    for k in range(8):
        p = make_profile(shape, burrs=2, rng=[9, k])
        try:
            r = process_profile(p.x, p.z, p.valid, model="line", rng=0)
        except DataError as err:
            assert "model does not fit" in err.message
            n_level += 1
            continue
        assert r.burrs.eps < 10 * p.sigma0 * 3      # never mm
        assert r.burrs.mask.sum() < 0.08 * r.n_valid
    assert n_level >= 1


def test_scan_edge_flags_in_the_npz_and_json(tmp_path):
    """``at_scan_edge`` per burr segment: a burr on the scan's first profile and one next to a
    dropout are flagged, one in the middle of an inner profile is not (JSON key and NPZ
    ``segment_at_scan_edge`` in the same order)."""
    rows = [_step(10 + k, high=0.0) for k in range(5)]        # a burr at x = 4.8..5.2 on each
    x = np.array([r[0] for r in rows])
    z = np.array([r[1] for r in rows])
    z[2, (x[2] > 5.2) & (x[2] < 5.5)] = np.nan                  # a dropout right after profile 2's
    src, npz, js = tmp_path / "s.npz", tmp_path / "o.npz", tmp_path / "o.json"
    np.savez(src, x=x, z=z, y=np.arange(5.0))
    assert cli_main(["scan", str(src), "--model", "line", "--npz", str(npz)]) == 0
    assert cli_main(["scan", str(src), "--model", "line", "--json", str(js)]) == 0
    with np.load(npz) as f:
        assert f["segment_profile"].tolist() == [0, 1, 2, 3, 4]
        assert f["segment_at_scan_edge"].tolist() == [True, False, True, False, True]
    doc = json.loads(js.read_text())
    assert [b["at_scan_edge"] for p in doc["profiles"] for b in p["burrs"]] == \
        [True, False, True, False, True]
