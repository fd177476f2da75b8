"""The inspect command: exact files and keys, byte-stable, errors as one line, clouds, STEP."""
import csv
import importlib.util
import json

import numpy as np
import open3d as o3d
import pytest
from inspect_cases import case

from deburr_lab.cli import main
from deburr_lab.errors import DataError
from deburr_lab.inspect.scanpoints import from_scan, read_scan_points
from deburr_lab.io.cloud import read_point_cloud
from deburr_lab.io.mesh import load_mesh
from deburr_lab.paths import data_file

KEYS = ["burr", "burr_id", "deviation_mm", "matched", "region"]          # issue 14, exact
COLUMNS = ["burr_id", "n_points", "x", "y", "z", "length_mm", "max_height_mm",
           "mean_height_mm", "area_mm2", "volume_mm3", "region"]


@pytest.fixture(scope="module")
def scan_npz(tmp_path_factory):
    sim = case(n_profiles=150)          # small: the command runs three times here
    path = tmp_path_factory.mktemp("scan") / "part.npz"
    np.savez(path, x=sim.scan.x, z=np.where(sim.scan.valid, sim.scan.z, np.nan), y=sim.scan.y)
    return path, sim


def test_inspect_writes_the_contract_byte_stable(scan_npz, tmp_path, capsys):
    path, sim = scan_npz
    ref = str(data_file("cad", "featuretype.STL"))
    outs = [tmp_path / "a", tmp_path / "b"]
    for out, quiet in zip(outs, ([], ["--quiet"])):
        capsys.readouterr()
        assert main(["inspect", str(path), "--reference", ref, "--out", str(out),
                     "--seed", "3", *quiet]) == 0
        err = capsys.readouterr().err.strip().splitlines()
        if quiet:
            assert err == []
        else:   # issue 16 req 3: the closing summary line
            assert err[-1].startswith(f"{sim.scan.z.shape[0]} profiles, ") and " burr" in err[-1]
    names = sorted(p.name for p in outs[0].iterdir())
    assert {"registration.json", "points.npz", "burrs.csv", "report.html"} <= set(names)
    for name in names:
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name
    reg = json.loads((outs[0] / "registration.json").read_text())
    assert list(reg)[:5] == ["transform", "fitness", "rmse_mm", "method", "converged"]
    assert np.asarray(reg["transform"]).shape == (4, 4)
    with np.load(outs[0] / "points.npz") as z:
        assert sorted(z.files) == KEYS
        n, m = sim.scan.z.shape
        assert all(z[k].shape == (n * m,) for k in KEYS)     # row-major, dropouts included
        assert np.all(np.isnan(z["deviation_mm"][~sim.scan.valid.ravel()]))
        assert z["burr"].sum() > 0 and np.all(z["burr_id"][z["burr"]] >= 0)
    with open(outs[0] / "burrs.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == COLUMNS and len(rows) - 1 == reg["n_burrs"] > 0


def test_bad_registration_is_exit_2_one_line_nothing_written(scan_npz, tmp_path, capsys):
    path, _ = scan_npz
    out = tmp_path / "out"
    code = main(["inspect", str(path), "--reference", str(data_file("cad", "angle_block.STL")),
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert err.startswith("deburr-lab: error: ") and err.count("\n") == 1
    assert "registration does not hold" in err and "fitness" in err and "rmse" in err


@pytest.mark.parametrize("args, words", [
    (["--roi", "1,0,0,1"], "--roi"),
    (["--init", "nope.json"], "--init"),
    (["--units", "mm", "--scan-axis", "x"], "point clouds"),
])
def test_bad_options_are_one_line_errors(scan_npz, tmp_path, capsys, args, words):
    path, _ = scan_npz
    code = main(["inspect", str(path), "--reference", str(data_file("cad", "featuretype.STL")),
                 "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err
    assert code == 2 and words in err and err.count("\n") == 1


def _write_cloud(path, pts):
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    o3d.io.write_point_cloud(str(path), pc, write_ascii=True)


def test_unstructured_cloud_is_binned_in_bounded_memory(tmp_path):
    # 149,000 scattered points (issue 14: binned at the median level gap they asked for
    # 149,014 x 19,126 cells, 23.6 GB); now about sqrt(N) profiles of sqrt(N) points
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0, 100, 149_000), rng.uniform(0, 60, 149_000),
                           rng.normal(0, 0.01, 149_000)])
    path = tmp_path / "c.ply"
    _write_cloud(path, pts)
    scan = read_point_cloud(path)
    n, m = scan.z.shape
    assert n * m <= 8 * len(pts)
    # one flat row holding 19,126 of the points: a grid would be mostly empty cells - an error
    # naming the option, and inspect reads the cloud as points (no grid at all)
    pts[:19_126, 1] = 30.0
    _write_cloud(path, pts)
    with pytest.raises(DataError, match="--bin-width"):
        read_point_cloud(path)
    sp = read_scan_points(path)
    assert sp.points.shape == (149_000, 3) and sp.n_out == 149_000


def test_cloud_results_map_back_to_file_order(tmp_path):
    rng = np.random.default_rng(1)
    y = np.repeat(np.arange(30) * 0.5, 40)
    x = np.tile(np.linspace(0, 20, 40), 30)
    pts = np.column_stack([x, y, rng.normal(0, 0.01, x.size)])[rng.permutation(x.size)]
    pts[5] = np.nan                              # a non-finite point keeps its slot
    path = tmp_path / "s.pcd"
    _write_cloud(path, pts)
    sp = read_scan_points(path)
    assert sp.n_out == len(pts) and not sp.grid
    np.testing.assert_allclose(sp.points, pts[sp.out_index], atol=1e-6)
    assert 5 not in sp.out_index
    swapped = read_scan_points(path, scan_axis="x")   # (X, Y, Z) stays the file's frame
    np.testing.assert_allclose(swapped.points, pts[swapped.out_index], atol=1e-6)


def test_step_loads_in_its_declared_units():
    stl = load_mesh(data_file("cad", "featuretype.STL"))         # inch, x 25.4
    step = load_mesh(data_file("cad", "featuretype.STEP"))
    np.testing.assert_allclose(step.extents, stl.extents, rtol=1e-6)    # 127 x 63.5 x 34.925
    assert step.metadata["source_units"] == "inch"
    np.testing.assert_allclose(load_mesh(data_file("cad", "featuretype.STEP"), units="inch")
                               .extents, stl.extents, rtol=1e-6)
    with pytest.raises(DataError, match="declares its length unit as 'inch'"):
        load_mesh(data_file("cad", "featuretype.STEP"), units="mm")


def test_missing_step_reader_names_the_package(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "cascadio" else real(name, *a))
    with pytest.raises(DataError, match="pip install cascadio"):
        load_mesh(data_file("cad", "featuretype.STEP"))


def test_grid_points_are_row_major():
    sim = case()
    sp = from_scan(sim.scan)
    n, m = sim.scan.z.shape
    assert sp.n_out == n * m
    np.testing.assert_array_equal(sp.out_index, sp.row * m + sp.col)


def test_plan_sets_region_and_epsilon_per_x_range(scan_npz, tmp_path):
    path, sim = scan_npz
    x = sim.points.points[:, 0]
    split = float(np.median(x[sim.on_burr & (sim.height > 0.2)]))   # beads on both sides
    plan = tmp_path / "plan.json"
    # the right half gets an epsilon no burr reaches: no burr there, and region 1
    plan.write_text(json.dumps({"regions": [
        {"name": "left", "x_min": -1e4, "x_max": split, "eps": "auto"},
        {"name": "right", "x_min": split, "x_max": 1e4, "eps": 5.0}]}))
    out = tmp_path / "out"
    assert main(["inspect", str(path), "--reference", str(data_file("cad", "featuretype.STL")),
                 "--out", str(out), "--plan", str(plan), "--seed", "3", "--quiet"]) == 0
    with np.load(out / "points.npz") as z:
        burr, region, matched = z["burr"], z["region"], z["matched"]
    xo = sim.points.scatter(x, np.nan)
    left = xo < split
    assert np.array_equal(region[matched], np.where(left, 0, 1)[matched])
    assert (region[~matched] == -1).all()
    assert burr[left].sum() > 0 and burr[~left].sum() == 0
    with open(out / "burrs.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and {r["region"] for r in rows} == {"0"}
