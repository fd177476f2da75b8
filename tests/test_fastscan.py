"""deburr_lab.fastscan: the scan --npz fast path gives the reference pipeline's arrays."""
import numpy as np
import pytest

from deburr_lab.cli import main
from deburr_lab.engine.arrays import results_to_arrays
from deburr_lab.engine.fast import FAST_MODELS, scan_arrays
from deburr_lab.engine.profile import process_scan
from deburr_lab.io.formats import read_scan
from deburr_lab.io.npz import write_scan_npz
from deburr_lab.io.scan import Scan
from deburr_lab.sim.synthetic import make_sweep, to_scan

FLOAT_KEYS = ("distance_mm", "r2", "eps_mm", "pvalue")


def _scan(family, seed, n_profiles=4, n_points=500, shift=0.0):
    """Burrs, spikes, clutter and dropouts on every profile; profile 1 is all dropouts."""
    kw = dict(width=12.0) if family == "circle" else {}
    sweep = make_sweep(family, n_profiles, n_points=n_points, rng=seed, burrs=2, dropouts=3,
                       spikes=3, outlier_fraction=0.3, **kw)
    scan = to_scan(sweep)
    z = np.array(scan.z) + shift
    z[1] = np.nan
    return Scan(x=scan.x, z=z, valid=np.isfinite(z), y=scan.y, ids=scan.ids, counts=scan.counts)


def _reference(scan, model, **kw):
    return results_to_arrays(scan, list(process_scan(scan, model=model, **kw)))


def _assert_same(fast, ref):
    assert list(fast) == list(ref)
    for key, want in ref.items():
        got = fast[key]
        assert got.dtype == want.dtype and got.shape == want.shape, key
        if key in FLOAT_KEYS:
            close = np.isclose(got, want, rtol=0.0, atol=1e-9, equal_nan=True)
            rounded = np.round(got, 6) == np.round(want, 6)
            assert np.all(close | rounded), key
        else:
            np.testing.assert_array_equal(got, want, err_msg=key)


OPTIONS = [
    dict(),                                            # threshold auto, eps auto, sensor above
    dict(threshold=0.02),                              # fixed threshold
    dict(eps=0.015),                                   # fixed eps
    dict(sensor=(0.0, -200.0)),                        # sensor below: the sign flips
    dict(sensor=(1.0, 150.0), threshold=0.015, eps=0.02),
]


@pytest.mark.parametrize("family", ["line", "poly4", "circle"])
@pytest.mark.parametrize("opts", OPTIONS, ids=lambda o: ",".join(sorted(o)) or "defaults")
def test_scan_arrays_equal_the_pipeline(family, opts):
    scan = _scan(family, seed=11)
    ref = _reference(scan, family, rng=5, **opts)
    fast = scan_arrays(scan, family, rng=5, **opts)
    _assert_same(fast, ref)
    # the scan exercises what it should: burrs found, the all-dropout profile left empty
    assert fast["n_burrs"].sum() > 0 and fast["burr"].any()
    assert fast["model"][1] == "" and not fast["inlier"][1].any()
    assert np.isnan(fast["distance_mm"][1]).all()
    assert set(fast["model"][[0, 2, 3]]) == {family}


@pytest.mark.parametrize("family", ["poly1", "poly2", "poly6"])
def test_other_polynomial_degrees(family):
    scan = _scan(family, seed=4, n_profiles=3, n_points=400)
    _assert_same(scan_arrays(scan, family, rng=2), _reference(scan, family, rng=2))


def test_generator_and_none_seeds_follow_the_pipeline():
    scan = _scan("line", seed=3, n_profiles=3, n_points=300)
    gen_ref = _reference(scan, "line", rng=np.random.default_rng(8))
    _assert_same(scan_arrays(scan, "line", rng=np.random.default_rng(8)), gen_ref)


def test_other_models_and_bad_options_run_the_reference():
    scan = _scan("line", seed=6, n_profiles=3, n_points=300)
    assert "ellipse" not in FAST_MODELS
    _assert_same(scan_arrays(scan, "ellipse", rng=1), _reference(scan, "ellipse", rng=1))
    # a bad eps fails every profile in the reference: same (empty) arrays
    bad = scan_arrays(scan, "line", eps="big", rng=1)
    _assert_same(bad, _reference(scan, "line", eps="big", rng=1))
    assert not bad["model"].any()


def test_rigid_shift_in_z_keeps_the_burr_masks():
    base = scan_arrays(_scan("poly4", seed=9), "poly4", rng=3)
    moved = scan_arrays(_scan("poly4", seed=9, shift=25.0), "poly4", rng=3)
    np.testing.assert_array_equal(moved["burr"], base["burr"])
    np.testing.assert_array_equal(moved["n_burrs"], base["n_burrs"])


@pytest.mark.parametrize("family", ["line", "circle"])
def test_cli_npz_is_the_fast_arrays_and_byte_stable(family, tmp_path, capsys):
    scan = _scan(family, seed=12, n_profiles=3, n_points=400)
    src = tmp_path / "scan.npz"
    write_scan_npz(scan, src)
    outs = []
    for k in range(2):
        out = tmp_path / f"out{k}.npz"
        assert main(["scan", str(src), "--model", family, "--seed", "7", "--npz", str(out)]) == 0
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    want = scan_arrays(read_scan(src), family, rng=7)
    with np.load(tmp_path / "out0.npz") as got:
        assert sorted(got.files) == sorted(want)
        for key, arr in want.items():
            assert got[key].dtype == arr.dtype and got[key].shape == arr.shape, key
            np.testing.assert_array_equal(got[key], arr, err_msg=key)
    # the reference pipeline agrees with the file too
    _assert_same({k: want[k] for k in want}, _reference(read_scan(src), family, rng=7))


def test_cli_scan_where_no_profile_fits_is_a_one_line_error(tmp_path, capsys):
    x = np.linspace(0.0, 10.0, 40)
    z = np.full((2, 40), np.nan)
    z[:, :3] = 0.0                       # 3 valid points per profile: a line needs 5
    src = tmp_path / "few.npz"
    np.savez(src, x=x, z=z)
    out = tmp_path / "out.npz"
    assert main(["scan", str(src), "--model", "line", "--npz", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no profile could be processed" in err and str(src) in err
    assert "only 3 valid points" in err and not out.exists()


def test_npz_writer_gives_zipfiles_bytes():
    """write_npz's own ZIP writer (threaded CRC, headers patched) = zipfile's archive, byte for
    byte; arrays it cannot stream (Fortran order, strided) go through zipfile itself."""
    import io

    from deburr_lab.io.atomic import _write_npz_zipfile, write_npz

    def reference(arrays):
        buf = io.BytesIO()
        _write_npz_zipfile(buf, arrays)
        return buf.getvalue()

    arrays = scan_arrays(_scan("line", seed=2, n_profiles=3, n_points=300), "line", rng=1)
    assert write_npz(arrays) == reference(arrays)
    odd = {"empty": np.zeros((0, 3)), "scalar": np.array(3.5),
           "text": np.array(["ab", ""], dtype="<U12"), "flags": np.array([True, False])}
    assert write_npz(odd) == reference(odd)
    with np.load(io.BytesIO(write_npz(odd))) as got:
        for key, want in odd.items():
            np.testing.assert_array_equal(got[key], want)
    odd["fortran"] = np.asfortranarray(np.arange(12.0).reshape(3, 4))
    odd["strided"] = np.arange(10)[::2]
    assert write_npz(odd) == reference(odd)


@pytest.mark.parametrize("family", ["line", "poly4", "circle"])
def test_section_changes_follow_the_trackers_cold_fallback(family):
    """Two different parts in one scan: at the change the warm start keeps few inliers, a cold
    start runs and the better score wins - as Tracker.fit decides."""
    from deburr_lab.fit.tracking import Tracker

    kw = dict(width=12.0) if family == "circle" else {}
    first = make_sweep(family, 3, n_points=400, rng=21, burrs=1, **kw)
    second = make_sweep(family, 3, n_points=400, rng=22, burrs=1, outlier_fraction=0.45,
                        z_offset=3.0, **kw)
    scan = to_scan(first + second)
    for opts in (dict(), dict(threshold=0.02)):
        _assert_same(scan_arrays(scan, family, rng=4, **opts),
                     _reference(scan, family, rng=4, **opts))
    # the scan does exercise the fallback: the reference tracker goes cold at the change
    tracker = Tracker(family, threshold=0.02)
    for i in range(len(scan)):
        p = scan.profile(i)
        tracker.fit(np.column_stack([p.x[p.valid], p.z[p.valid]]), rng=i)
    assert tracker.n_cold >= 2


@pytest.mark.parametrize("family", ["line", "poly4"])
def test_threaded_burr_step_gives_the_same_arrays(family, monkeypatch):
    """Large scans run the burr step in a second thread (chunks fitted here: while the next
    chunk is fitted; the run_track part: split in two): same arrays (small chunks here so that
    both buffers and the hand-over are exercised)."""
    import deburr_lab.engine.fast as fastscan

    scan = _scan(family, seed=15, n_profiles=7, n_points=300)
    for opts in (dict(sensor=(0.0, -150.0)), dict(threshold=0.02)):
        serial = scan_arrays(scan, family, rng=6, **opts)
        monkeypatch.setattr(fastscan, "THREAD_MIN_PROFILES", 1)
        monkeypatch.setattr(fastscan, "CHUNK", 2)
        threaded = scan_arrays(scan, family, rng=6, **opts)
        monkeypatch.undo()
        for key, want in serial.items():
            np.testing.assert_array_equal(threaded[key], want, err_msg=key)
        _assert_same(threaded, _reference(scan, family, rng=6, **opts))


def _hard_scan(family, seed):
    """A sweep with a profile too short to fit, an all-dropout one, an empty one (counts 0), a
    pure-noise one (the fit fails) and a part change, before and after the first good fit."""
    kw = dict(width=12.0) if family == "circle" else {}
    parts = make_sweep(family, 4, n_points=300, rng=seed, burrs=1, **kw) + \
        make_sweep(family, 4, n_points=300, rng=seed + 1, burrs=1, z_offset=2.0,
                   outlier_fraction=0.4, **kw)
    scan = to_scan(parts)
    z = np.array(scan.z)
    x = np.array(scan.x)
    valid = np.array(scan.valid)
    counts = np.array(scan.counts)
    z[0] = np.nan                                       # all dropouts, before any model
    z[1, 4:] = np.nan                                   # 4 valid points: too few
    counts[3] = 0                                       # no points
    noise = np.random.default_rng(seed).uniform(-30.0, 30.0, z.shape[1])
    z[5] = noise                                        # nothing to fit after the first model
    valid = np.isfinite(z) & (np.arange(z.shape[1]) < counts[:, None])
    return Scan(x=x, z=np.where(valid, z, np.nan), valid=valid, y=scan.y, ids=scan.ids,
                counts=counts)


@pytest.mark.parametrize("family", ["line", "poly2", "circle"])
def test_failures_and_the_run_track_hand_over(family):
    """The sweep goes to ransac.track's kernel right after the automatic threshold's first fit,
    continuing the Tracker's state (model and inlier ratio); failures before and after the
    hand-over (too few points, dropouts, empty profiles, fits that fail) and their messages are
    the pipeline's."""
    import deburr_lab.engine.fast as fastscan

    scan = _hard_scan(family, seed=31)
    for opts in (dict(), dict(threshold=0.02)):
        ref_results = list(process_scan(scan, model=family, rng=3, **opts))
        arrays, messages = fastscan.scan_arrays_and_failures(scan, family, rng=3, **opts)
        _assert_same(arrays, results_to_arrays(scan, ref_results))
        assert messages == [r.message for r in ref_results if not hasattr(r, "burrs")]
        assert len(messages) >= 3 and arrays["model"][2] == family


def test_compiled_kernel_vector_conversion_is_the_python_one():
    """finish_all turns run()'s kernel vectors into the model parameters itself: bit for bit
    what fastscan._from_kernel (ransac.build_model's arithmetic) gives, signs and the
    vertical-normal edge cases included."""
    from deburr_lab.engine import _kernels as FK
    from deburr_lab.engine.fast import _CIRCLE, _LINE, _POLY, _from_kernel

    rng = np.random.default_rng(0)
    vecs = [rng.normal(size=3) * s for s in (1e-3, 1.0, 50.0) for _ in range(300)]
    vecs += [np.array(v, float) for v in ([0.0, 1.0, 2.0], [0.0, -1.0, 2.0], [1.0, 0.0, -3.0],
                                          [-1.0, 0.0, 3.0], [1.0, 1e-16, 1.0],
                                          [-1.0, -1e-16, 1.0], [-0.6, -0.8, 0.1])]
    for family, deg in ((_LINE, 1), (_CIRCLE, 0), (_POLY, 1), (_POLY, 4)):
        for v in vecs:
            w = np.concatenate([v, rng.normal(size=deg + 4)])
            want = _from_kernel(family, deg, w)[0]
            got = np.zeros(want.shape[0])
            FK.prm_from_kernel(family, deg, w, got)
            assert got.tobytes() == want.tobytes(), (family, deg, v)
