"""scan --json written from the arrays: the same bytes as json.dumps of the per-profile dicts, and
every number formatted exactly as Python's repr(round(v, 6)) (ties, signed zeros, exponents)."""
import json

import numpy as np
import pytest

from deburr_lab.cli.options import json_bytes
from deburr_lab.engine import run_scan
from deburr_lab.engine.serialize import (
    mm_list_bytes,
    failure_summary,
    round_mm_array,
    scan_json_bytes,
    short_reason,
)
from deburr_lab.io.scan import Scan
from deburr_lab.models import get_model
from deburr_lab.sim.synthetic import make_sweep, to_scan


def _python(values):
    return json.dumps([None if v != v else round(v, 6) for v in values.tolist()],
                      separators=(",", ":")).encode("ascii")


EDGES = np.array([0.0, -0.0, 1e-7, -1e-7, 4.9e-7, 5e-7, -5e-7, 5.000001e-7, 1.5e-6, 2.5e-6,
                  1e-6, 9.9e-5, 1e-4, 0.0001005, 0.0012345, 0.0012355, 1.0, 2.5, -2.5, 10.0,
                  123.4565, 123.4575, 0.1 + 0.2, 1 / 3, -1 / 3, 1e6, -123456.7890125,
                  3999999999.9999995, np.nan, 0.000123, 1.2e-5, -1.2e-5])


def test_edge_values_format_as_python():
    assert mm_list_bytes(EDGES) == _python(EDGES)


@pytest.mark.parametrize("scale", [1e-6, 1e-4, 1e-2, 1.0, 1e3, 1e9])
def test_random_values_format_as_python(scale):
    rng = np.random.default_rng(int(scale * 1e6) % 2**32)
    values = rng.normal(0.0, scale, 20000)
    # decimal ties of the 6th place and their neighbours
    ties = (rng.integers(-10**7, 10**7, 2000) + 0.5) / 1e6
    values = np.concatenate([values, ties, np.nextafter(ties, np.inf),
                             np.nextafter(ties, -np.inf)])
    assert mm_list_bytes(values) == _python(values)
    rows = values[: 4 * (len(values) // 4)].reshape(-1, 4)
    want = json.dumps([[round(v, 6) for v in row] for row in rows.tolist()],
                      separators=(",", ":")).encode("ascii")
    assert mm_list_bytes(rows.ravel(), 4) == want


def test_round_mm_array_is_python_round():
    rng = np.random.default_rng(5)
    values = np.concatenate([EDGES, rng.normal(0, 3, 5000), (rng.integers(-10**6, 10**6, 500)
                                                              + 0.5) / 1e6])
    got = round_mm_array(values)
    want = np.array([v if v != v else round(v, 6) for v in values.tolist()])
    assert np.array_equal(got, want, equal_nan=True)
    assert np.array_equal(np.signbit(got), np.signbit(want))


def _scan(family, seed):
    kw = dict(width=12.0) if get_model(family).capabilities.closed else {}
    scan = to_scan(make_sweep(family, 5, n_points=400, rng=seed, burrs=2, dropouts=2, spikes=2,
                              outlier_fraction=0.3, **kw))
    z = np.array(scan.z)
    z[1] = np.nan
    z[3, 3:] = np.nan
    return Scan(x=scan.x, z=z, valid=np.isfinite(z), y=scan.y, ids=scan.ids + 7,
                counts=scan.counts)


@pytest.mark.parametrize("family", ["line", "poly3", "circle", "corner", "ellipse"])
@pytest.mark.parametrize("opts", [dict(), dict(sensor=(0.0, -100.0), eps=0.01)],
                         ids=["defaults", "below"])
def test_scan_json_is_the_per_profile_json(family, opts):
    res = run_scan(_scan(family, 2), model=family, rng=4, **opts)
    slow = json_bytes({"profiles": [{"profile": int(res.batch.ids[i]),
                                     **res.profile(i).to_json_dict()} for i in range(len(res))]})
    assert scan_json_bytes(res) == slow
    doc = json.loads(slow)
    assert doc["profiles"][1]["error"] and doc["profiles"][1]["model"] is None


def test_failure_summary_names_the_reasons():
    res = run_scan(_scan("line", 1), model="line", rng=0)
    assert failure_summary(res) == \
        "2 of 5 profiles not fitted (all dropouts: 1; too few valid points: 1)"
    assert short_reason("corner fit failed: no second face (ghost: lies under the first face)") \
        == "corner: no second face"
    assert short_reason("only 3 valid points: model 'line' needs at least 5") == \
        "too few valid points"
