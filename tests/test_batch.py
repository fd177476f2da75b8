"""deburr-lab batch: one row per input, failures as rows, verified restarts, atomic folders, and a
real distributed.LocalCluster that writes the same bytes as the in-process run."""
import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from deburr_lab.batch import COLUMNS, MANIFEST, ScanTask, expand_inputs, run_batch, verified_row
from deburr_lab.cli import main
from deburr_lab.cli.batch import run_command
from deburr_lab.errors import DataError
from deburr_lab.io import write_scan_npz
from deburr_lab.sim.synthetic import make_sweep, to_scan

N_PROFILES = 6


@pytest.fixture(scope="module")
def scans(tmp_path_factory):
    """Three seeded sweeps, each profile with one planted burr, and one file that is no scan."""
    folder = tmp_path_factory.mktemp("scans")
    for k in range(3):
        sweep = make_sweep("poly2", N_PROFILES, rng=k, n_points=300, width=12.0, burrs=1)
        write_scan_npz(to_scan(sweep), folder / f"part{k}.npz")
    (folder / "broken.csv").write_text("not,a\nscan,at all\n")
    return folder


def _run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def _rows(out):
    with open(out / "summary.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _tree(folder):
    """{relative path: bytes} of every file but the manifests (they hold timings)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != MANIFEST and p.parent != folder}


def test_expand_inputs(scans, tmp_path):
    parts = [str(scans / f"part{k}.npz") for k in range(3)]
    assert expand_inputs([str(scans / "part*.npz")], (".npz",)) == parts
    assert expand_inputs([parts[1], str(scans / "part*.npz")], (".npz",)) == \
        [parts[1], parts[0], parts[2]]
    assert expand_inputs([str(scans)], (".npz", ".csv")) == [str(scans / "broken.csv"), *parts]
    with pytest.raises(DataError, match="matches no file"):
        expand_inputs([str(scans / "*.ply")], (".ply",))
    with pytest.raises(DataError, match="no such file"):
        expand_inputs([str(scans / "part9.npz")], (".npz",))
    twin = tmp_path / "part0.csv"
    twin.write_text("x,z\n0,1\n1,2\n")
    with pytest.raises(DataError, match="share the stem 'part0'"):
        expand_inputs([parts[0], str(twin)], (".npz", ".csv"))


def test_batch_rows_failures_index_and_exit_code(scans, tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = _run(["batch", scans / "part*.npz", scans / "broken.csv", "--out", out,
                         "--model", "poly2", "--scheduler", "inprocess"], capsys)
    assert code == 1
    rows = _rows(out)
    assert tuple(rows[0]) == COLUMNS and [Path(r["file"]).name for r in rows] == \
        ["part0.npz", "part1.npz", "part2.npz", "broken.csv"]
    assert [r["status"] for r in rows] == ["ok", "ok", "ok", "failed"]
    for r in rows[:3]:
        # the planted answer: every profile fitted, one burr segment per profile
        assert (r["n_profiles"], r["n_fitted"], r["n_burrs"]) == ("6", "6", "6")
        assert 0.05 < float(r["max_height_mm"]) < 2.0 and r["error"] == ""
        doc = json.loads((out / Path(r["file"]).stem / "result.json").read_text())
        assert sum(len(p["burrs"]) for p in doc["profiles"]) == 6
        assert float(r["max_height_mm"]) == max(b["height_mm"] for p in doc["profiles"]
                                                for b in p["burrs"])
    assert "no header row of x positions" in rows[3]["error"] and rows[3]["n_profiles"] == ""
    assert not (out / "broken").exists()
    # stderr: progress lines (not a terminal), the failure named, the summary line last
    lines = err.strip().splitlines()
    assert any("failed: " in line and "broken.csv" in line for line in lines)
    assert lines[-1].startswith("4 scans: 3 done, 1 failed; 18 profiles, 18 fitted, 18 burrs")
    index = (out / "index.html").read_text()
    assert index.count("/report.html'>") == 3 and "broken.csv" in index
    assert (out / "part0" / "report.html").exists()
    import pandas as pd

    table = pd.read_parquet(out / "summary.parquet")
    assert list(table.columns) == list(COLUMNS) and table["n_burrs"].tolist()[:3] == [6, 6, 6]
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_restart_skips_verified_scans_and_reruns_changed_ones(scans, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["batch", scans / "part*.npz", "--out", out, "--model", "poly2", "--scheduler",
            "inprocess", "--quiet"]
    assert _run(argv, capsys)[0] == 0
    first = _tree(out)
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("result.json")}
    code, _, err = _run(argv, capsys)
    assert code == 0 and err == "" and [r["status"] for r in _rows(out)] == ["skipped"] * 3
    assert {p: p.stat().st_mtime_ns for p in out.rglob("result.json")} == stamps
    # a file edited in one folder: that scan alone runs again, and gets the same bytes back
    (out / "part1" / "result.json").write_text("{}")
    _run(argv, capsys)
    assert [r["status"] for r in _rows(out)] == ["skipped", "ok", "skipped"]
    assert _tree(out) == first
    # other options: every scan runs again
    _run(argv + ["--eps", "0.05"], capsys)
    assert [r["status"] for r in _rows(out)] == ["ok"] * 3
    # --force: runs even verified ones
    _run(argv + ["--eps", "0.05", "--force"], capsys)
    assert [r["status"] for r in _rows(out)] == ["ok"] * 3


def _boom(command, argv):
    out = Path(argv[argv.index("--json") + 1]).parent
    (out / "half.json").write_text("{")
    raise KeyboardInterrupt


def test_a_stopped_scan_leaves_no_half_written_folder(scans, tmp_path):
    task = ScanTask(input=str(scans / "part0.npz"), name="part0", command="scan",
                    argv=(str(scans / "part0.npz"), "--model", "line", "--json",
                          "{out}/result.json", "--quiet"), runner=_boom)
    with pytest.raises(KeyboardInterrupt):
        run_batch([task], tmp_path, scheduler="inprocess")
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    # a folder left by a killed process (no chance to clean up) goes at the next start
    (tmp_path / ".tmp-part0-x1y2").mkdir()
    good = ScanTask(input=task.input, name="part0", command="scan", argv=task.argv,
                    runner=run_command)
    result = run_batch([good], tmp_path, scheduler="inprocess")
    assert [r["status"] for r in result.rows] == ["ok"]
    assert sorted(p.name for p in tmp_path.iterdir()) == \
        ["index.html", "part0", "summary.csv", "summary.parquet"]
    assert verified_row(good, tmp_path)["status"] == "skipped"
    shutil.copy(scans / "part1.npz", tmp_path / "changed.npz")
    moved = ScanTask(input=str(tmp_path / "changed.npz"), name="part0", command="scan",
                     argv=task.argv, runner=run_command)
    assert verified_row(moved, tmp_path) is None          # another input's bytes


@pytest.mark.parametrize("extra, message", [
    ([], "exactly one of --model, --plan or --reference"),
    (["--model", "line", "--reference", "part.stl"], "exactly one of"),
    (["--model", "spline"], "unknown model 'spline'"),
    (["--model", "line", "--scheduler", "inprocess", "--workers", "2"], "--workers does not apply"),
    (["--model", "line", "--scheduler", "localhost"], "--scheduler must be an address"),
    (["--model", "line", "--layout", "wide"], "invalid choice: 'wide'"),
])
def test_bad_arguments_are_exit_2(scans, tmp_path, capsys, extra, message):
    code, _, err = _run(["batch", scans / "part0.npz", "--out", tmp_path / "o", *extra], capsys)
    assert code == 2 and message in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


def test_reference_runs_the_inspect_command(scans, tmp_path, capsys):
    # part1 is a golden scan of another part: each input is a row, done or failed, never a crash.
    code, _, err = _run(["batch", scans / "part0.npz", "--out", tmp_path / "o", "--reference",
                         scans / "part1.npz"], capsys)
    assert code in (0, 1), err
    assert (tmp_path / "o" / "summary.csv").exists()


def test_plan_batch_writes_a_report_per_scan(scans, tmp_path, capsys):
    plan = tmp_path / "plan.yaml"
    plan.write_text("name: whole\nregions:\n  - {name: face, x_min: -100, x_max: 100, "
                    "model: poly2}\n")
    out = tmp_path / "out"
    code, _, err = _run(["batch", scans / "part0.npz", "--out", out, "--plan", plan, "--no-3d",
                         "--scheduler", "inprocess"], capsys)
    assert code == 0, err
    assert {"report.html", "burrs.csv", "regions.csv", MANIFEST} <= \
        {p.name for p in (out / "part0").iterdir()}
    assert _rows(out)[0]["n_burrs"] == "6"
    # editing the plan reruns the scan (the plan's sha256 is part of the options)
    argv = ["batch", scans / "part0.npz", "--out", out, "--plan", plan, "--no-3d",
            "--scheduler", "inprocess", "--quiet"]
    _run(argv, capsys)
    assert _rows(out)[0]["status"] == "skipped"
    plan.write_text(plan.read_text().replace("poly2", "poly3"))
    _run(argv, capsys)
    assert _rows(out)[0]["status"] == "ok"


@pytest.mark.slow      # ~10-25 s: two worker processes start and import the package
def test_local_cluster_gives_the_in_process_bytes(scans, tmp_path, capsys):
    """A real distributed.LocalCluster with two worker processes writes byte-identical scan
    folders (manifests aside: they hold timings) and the same summary rows but the seconds."""
    inputs = [scans / f"part{k}.npz" for k in range(3)]
    local, alone = tmp_path / "cluster", tmp_path / "alone"
    code, _, err = _run(["batch", *inputs, "--out", local, "--model", "poly2", "--workers", "2",
                         "--quiet"], capsys)
    assert code == 0, err
    assert _run(["batch", *inputs, "--out", alone, "--model", "poly2", "--scheduler",
                 "inprocess", "--quiet"], capsys)[0] == 0
    assert _tree(local) == _tree(alone) and len(_tree(local)) == 6

    def strip(rows):
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]

    assert strip(_rows(local)) == strip(_rows(alone))
    for k in range(3):
        a = json.loads((local / f"part{k}" / MANIFEST).read_text())
        b = json.loads((alone / f"part{k}" / MANIFEST).read_text())
        assert a["files"] == b["files"] and a["options_sha256"] == b["options_sha256"]
    assert np.all([r["status"] == "ok" for r in _rows(local)])


def _worker_settings():
    import dask

    return (dask.config.get("distributed.worker.profile.enabled"),
            dask.config.get("distributed.admin.system-monitor.gil.enabled"))


def test_local_cluster_workers_run_without_profiler_and_gil_monitor():
    # the settings reach the worker processes (through their nannies), not only this process
    from distributed import Client

    from deburr_lab.batch.run import local_cluster

    with local_cluster(1) as cluster, Client(cluster) as client:
        assert set(client.run(_worker_settings).values()) == {(False, False)}
