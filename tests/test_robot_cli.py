"""``deburr-lab export``: the command-line contract of issue 15 requirement 4."""
import subprocess
import sys

import numpy as np
import pytest

from deburr_lab.cli import main
from deburr_lab.robot.build import build_toolpath
from deburr_lab.robot.export import read_program
from deburr_lab.robot.path import COLUMNS, BurrSpan
from deburr_lab.robot.tool import Cutter

EXT = {"krl": ".src", "rapid": ".mod", "urscript": ".script", "gcode": ".MPF"}


@pytest.fixture(scope="module")
def toolpath():
    x = np.linspace(0.0, 12.0, 25)
    span = BurrSpan(np.column_stack([x, 0 * x, 0 * x]), [[0, 0.3, 1.0]] * 25, [[1.0, 0, 0]] * 25,
                    1.3, 0.2)
    return build_toolpath([span], Cutter())


@pytest.fixture
def csv(tmp_path, toolpath):
    return toolpath.to_csv(tmp_path / "toolpath.csv")


def _run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("fmt", sorted(EXT))
def test_export_each_format(fmt, csv, toolpath, tmp_path, capsys):
    out = tmp_path / f"deburr{EXT[fmt]}"
    code, stdout, err = _run(["export", csv, "--format", fmt, "--out", out,
                              "--base", "100,0,500,180,0,0", "--tool", "0,0,160",
                              "--speed", "80"], capsys)
    assert code == 0 and err == ""
    assert stdout.splitlines() == [str(out)]
    got = read_program(fmt, out)
    pos = got["position"] - [100.0, 0.0, 500.0]
    pos[:, :2] *= -1                     # A = 180 (about z): x and y turn round
    assert np.abs(pos - toolpath.position).max() <= 1e-3


def test_max_lines_splits_into_numbered_parts(csv, tmp_path, capsys):
    out = tmp_path / "prog.src"
    code, stdout, _ = _run(["export", csv, "--format", "krl", "--out", out, "--max-lines", "40"],
                           capsys)
    files = stdout.splitlines()
    assert code == 0 and files[0] == str(out) and len(files) > 3
    assert [f.rsplit("/", 1)[-1] for f in files[1:4]] == ["prog_p001.src", "prog_p002.src",
                                                           "prog_p003.src"]
    main_text = out.read_text()
    assert "prog_p001( )" in main_text and "LIN {" not in main_text


def _lines(csv):
    return csv.read_text().splitlines()


def _cell(line, column, value):
    cells = line.split(",")
    cells[COLUMNS.index(column)] = value
    return ",".join(cells)


@pytest.mark.parametrize("edit, message", [
    (lambda L: [L[0]] + [_cell(r, "kind", "link") for r in L[1:]], "no cut rows"),
    (lambda L: L[:5] + [_cell(L[5], "z", "nan")] + L[6:], "line 6: NaN or inf in z"),
    (lambda L: L[:5] + [_cell(L[5], "i", "0.5")] + L[6:], "line 6: tool axis i,j,k is not a unit"),
    (lambda L: L[:5] + [L[5].rsplit(",", 2)[0]] + L[6:], "line 6: 12 cells"),
    (lambda L: ["x;y;z"] + L[1:], "line 1: header must be exactly"),
])
def test_bad_input_is_one_line_exit_2_and_no_file(csv, tmp_path, capsys, edit, message):
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(edit(_lines(csv))) + "\n")
    out = tmp_path / "out.src"
    code, stdout, err = _run(["export", bad, "--format", "krl", "--out", out], capsys)
    assert code == 2 and stdout == ""
    assert err.startswith(f"deburr-lab: error: {bad}: ") and message in err
    assert err.count("\n") == 1
    assert not out.exists()


def test_unknown_format_names_the_file(csv, tmp_path, capsys):
    code, _, err = _run(["export", csv, "--format", "fanuc", "--out", tmp_path / "x.ls"], capsys)
    assert code == 2 and err.startswith(f"deburr-lab: error: {csv}: unknown --format 'fanuc'")


@pytest.mark.parametrize("option, value, message", [
    ("--base", "1,2,3", "--base must be x,y,z,a,b,c"),
    ("--tool", "1,2", "--tool must be x,y,z or x,y,z,a,b,c"),
    ("--max-lines", "3", "--max-lines must be at least 20"),
    ("--speed", "0", "--speed must be a finite number > 0"),
])
def test_bad_options_are_one_line_exit_2(csv, tmp_path, capsys, option, value, message):
    code, _, err = _run(["export", csv, "--format", "krl", "--out", tmp_path / "x.src",
                         f"{option}={value}"], capsys)
    assert code == 2 and message in err and err.count("\n") == 1


def test_missing_file_and_folder(tmp_path, csv, capsys):
    code, _, err = _run(["export", tmp_path / "none.csv", "--format", "krl", "--out",
                         tmp_path / "x.src"], capsys)
    assert code == 2 and "none.csv: no such file" in err
    code, _, err = _run(["export", csv, "--format", "krl", "--out", tmp_path / "no" / "x.src"],
                        capsys)
    assert code == 2 and "does not exist" in err


def test_module_entry_point_without_traceback(csv, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text(",".join(COLUMNS) + "\n")
    r = subprocess.run([sys.executable, "-m", "deburr_lab", "export", str(bad), "--format",
                        "rapid", "--out", str(tmp_path / "x.mod")], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip() == f"deburr-lab: error: {bad}: header only, no rows"


def test_path_options_for_inspect_parse_to_the_defaults_and_back():
    import argparse

    from deburr_lab.cli.options import add_path_options, path_config
    from deburr_lab.robot.build import PathOptions
    from deburr_lab.robot.tool import Cutter

    parser = argparse.ArgumentParser()
    add_path_options(parser)
    cutter, opts, tol = path_config(parser.parse_args([]))
    assert cutter == Cutter() and opts == PathOptions() and tol == 0.01
    cutter, opts, tol = path_config(parser.parse_args(
        ["--placement", "end", "--tool-radius", "2", "--max-depth", "none", "--feed", "40",
         "--feed-min", "8", "--max-tilt-rate", "none", "--gouge-tol", "0.02"]))
    assert cutter.placement == "end" and cutter.radius == 2.0 and opts.max_depth is None
    assert (opts.feed, opts.feed_min, opts.max_tilt_rate, tol) == (40.0, 8.0, None, 0.02)
