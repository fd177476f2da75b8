"""Shared options: --units / --layout / --x-pitch on the commands that read scans, and output
paths that cannot be written named in one line (the OUTPUT, never the input, no errno)."""
import json

import numpy as np
import pytest

from deburr_lab.cli import main
from deburr_lab.sim.synthetic import make_profile


@pytest.fixture
def profile_csv(tmp_path):
    p = make_profile("line", n_points=200, width=10.0, rng=1)
    path = tmp_path / "prof.csv"
    path.write_text("x,z\n" + "".join(f"{x:.6f},{z:.6f}\n" for x, z in zip(p.x, p.z)))
    return path


def _run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.err


def _one_error(code, err):
    assert code == 2 and err.startswith("deburr-lab: error: ") and err.count("\n") == 1, err
    assert "Errno" not in err and "Traceback" not in err


def test_unknown_suffix_is_exit_2_with_the_known_ones(profile_csv, tmp_path, capsys):
    txt = tmp_path / "prof.txt"
    txt.write_bytes(profile_csv.read_bytes())
    code, err = _run(["scan", txt, "--model", "line", "--json", tmp_path / "o.json"], capsys)
    _one_error(code, err)
    assert "prof.txt" in err and "use one of .csv, .npz, .json, .ply, .pcd" in err


@pytest.mark.parametrize("make_out, words", [
    (lambda t: t, "is a folder; --json needs a file name"),
    (lambda t: t / "missing" / "o.json", "output folder"),
    (lambda t: t / "prof.csv" / "o.json", "is a file, not a folder"),
    (lambda t: t / "prof.csv", "would overwrite the input"),
])
def test_output_errors_name_the_output(profile_csv, tmp_path, capsys, make_out, words):
    before = profile_csv.read_bytes()
    out = make_out(tmp_path)
    code, err = _run(["scan", profile_csv, "--model", "line", "--json", out], capsys)
    _one_error(code, err)
    assert words in err and f"error: {out}:" in err
    assert profile_csv.read_bytes() == before


def test_a_folder_output_that_is_a_file(profile_csv, tmp_path, capsys):
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"name": "p", "regions": [{"name": "a", "x_min": -50,
                                                          "x_max": 50, "model": "line"}]}))
    code, err = _run(["report", profile_csv, "--plan", plan, "--out", plan, "--no-3d"], capsys)
    _one_error(code, err)
    assert f"error: {plan}:" in err


def test_a_write_error_names_the_output_in_words(profile_csv, tmp_path, capsys, monkeypatch):
    from deburr_lab.cli import profile as profile_cmd

    out = tmp_path / "o.json"

    def refuse(path, data):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(profile_cmd, "write_atomic", refuse)
    code, err = _run(["profile", profile_csv, "--model", "line", "--json", out], capsys)
    _one_error(code, err)
    assert err.strip() == f"deburr-lab: error: {out}: permission denied"


def test_units_option_on_profile_and_scan(tmp_path, capsys):
    """A profile written in micrometres is refused with a hint, then read with --units um:
    the fitted line's parameters are those of the mm file."""
    p = make_profile("line", n_points=200, width=10.0, rng=2)
    mm, um = tmp_path / "mm.csv", tmp_path / "um.csv"
    mm.write_text("x,z\n" + "".join(f"{x:.6f},{z:.6f}\n" for x, z in zip(p.x, p.z)))
    um.write_text("x,z\n" + "".join(f"{1000 * x:.3f},{1000 * z:.3f}\n" for x, z in zip(p.x, p.z)))
    code, err = _run(["profile", um, "--model", "line", "--json", tmp_path / "a.json"], capsys)
    assert code == 2 and "micrometres" in err
    for cmd in ("profile", "scan"):
        outs = []
        for src, extra in ((mm, []), (um, ["--units", "um"])):
            out = tmp_path / f"{cmd}-{src.stem}.json"
            code, err = _run([cmd, src, "--model", "line", *extra, "--json", out, "-q"], capsys)
            assert code == 0 and err == "", err
            doc = json.loads(out.read_text())
            outs.append(doc if cmd == "profile" else doc["profiles"][0])
        np.testing.assert_allclose(list(outs[1]["params"].values()),
                                   list(outs[0]["params"].values()), atol=1e-6)


def test_rows_layout_with_pitch_from_the_command_line(tmp_path, capsys):
    """Rows of z only (no header): --x-pitch/--x-offset give x; without them, exit 2 naming the
    layout expected."""
    p = make_profile("poly2", n_points=100, width=10.0, rng=4)   # z not monotonic: not x
    path = tmp_path / "z.csv"
    path.write_text("\n".join(",".join(f"{z:.6f}" for z in p.z) for _ in range(3)) + "\n")
    code, err = _run(["scan", path, "--model", "line", "--json", tmp_path / "o.json"], capsys)
    _one_error(code, err)
    assert "row-per-profile CSV" in err and "--x-pitch" in err
    pitch, x0 = float(p.x[1] - p.x[0]), float(p.x[0])
    code, err = _run(["scan", path, "--model", "line", "--x-pitch", repr(pitch),
                      f"--x-offset={x0!r}", "--json", tmp_path / "o.json", "-q"], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "o.json").read_text())
    assert len(doc["profiles"]) == 3 and doc["profiles"][0]["n_points"] == 100
    code, err = _run(["scan", path, "--model", "line", "--x-offset=1", "--json",
                      tmp_path / "o.json"], capsys)
    _one_error(code, err)
    assert "--x-offset needs --x-pitch" in err
