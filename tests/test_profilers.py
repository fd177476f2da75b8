"""Row-per-profile exports of laser profilers (Keyence LJ-X, LMI Gocator) and read_scan's dispatch.

The Gocator files below are small hand-written files in the shape of a real firmware 5.1 export
(sections closed by ``End``, a ``Part`` section with a ``Y\\X`` header of x positions, empty cells
for no data; see the docstring of :mod:`deburr_lab.io.profilers` for the sources).
"""
import numpy as np
import pytest

from deburr_lab import io
from deburr_lab.errors import DataError
from deburr_lab.io.formats import sniff_csv_layout
from deburr_lab.io.profilers import read_profiler_csv
from deburr_lab.sim.synthetic import make_profile

GOCATOR_PART = """Info
CSV Version,Sensor Count,Trigger Mode,Trigger Rate,Trigger Delay Domain,Trigger Delay,Operation Mode,XResolution,YResolution,ZResolution,YSpeed,Layout
2,1,0,1.00000,0,0.00000,3,0.30000,0.30000,0.00300,100.00000,0
End

DeviceInfo
ID,Model,Version,Exposure Mode
40959,313109A-LED-B-01,5.1.6.79,1
End

Part
Frame,Source,Time,Encoder,Z Encoder,Inputs,Row Count,Column Count,X Offset,Y Offset,Z Offset
1,0,544820424776,0,0,0,3,4,-67.50000,-63.60000,1.69400
Y\\X,-67.50000,-67.20000,-66.90000,-66.60000
-63.60000,,,,
-63.30000,1.25000,1.26000,,1.28000
-63.00000,1.30000,,1.32000,1.33000
End

"""

GOCATOR_PROFILE = """Info
CSV Version,Sensor Count
2,1
End

Profile
Frame Count,Column Count,X Offset,Y Offset,Z Offset
2,3,-10.0,0.0,0.0
Frame,Source,Time,Encoder,Z Encoder,Inputs,Exposure,Y,Axis,-10.0,-9.5,-9.0
0,0,100,0,0,0,50,0.0,Z,2.5,2.6,
0,0,100,0,0,0,50,0.0,I,200,210,0
1,0,200,10,0,0,50,0.2,Z,2.7,,2.9
1,0,200,10,0,0,50,0.2,I,220,0,230
End
"""


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_keyence_rows_with_markers_and_empty_cells(tmp_path):
    path = _write(tmp_path, "ljx.csv", "Profile No.,10.0,10.5,11.0,11.5\n"
                                       "1,1.000,1.001,-99999,1.003\n"
                                       "2,2.000,,-99.999,-99999.9999\n")
    scan = io.read_scan(path)
    assert scan.meta["reader"] == "profiler_csv" and len(scan) == 2
    np.testing.assert_array_equal(scan.x[0], [10.0, 10.5, 11.0, 11.5])
    np.testing.assert_array_equal(scan.valid, [[1, 1, 0, 1], [1, 0, 0, 0]])
    assert scan.z[0, 3] == 1.003 and np.isnan(scan.z[1, 1:]).all()
    assert scan.counts.tolist() == [4, 4] and np.isnan(scan.y).all()   # the label is not "y"


def test_tab_separated_keyence_save_file(tmp_path):
    path = _write(tmp_path, "ljv.csv", "y\t0.0\t20.0\t40.0\n0.0\t5.0\t5.1\t5.2\n0.1\t5.3\t\t5.5\n")
    scan = io.read_scan(path)
    assert scan.y.tolist() == [0.0, 0.1]
    np.testing.assert_array_equal(scan.valid, [[1, 1, 1], [1, 0, 1]])
    assert scan.z[1, 2] == 5.5


def test_gocator_part_section(tmp_path):
    scan = io.read_scan(_write(tmp_path, "replay.csv", GOCATOR_PART))
    assert scan.meta["section"] == "Part" and len(scan) == 3
    np.testing.assert_array_equal(scan.x[0], [-67.5, -67.2, -66.9, -66.6])
    np.testing.assert_array_equal(scan.y, [-63.6, -63.3, -63.0])
    assert not scan.valid[0].any()                       # an all-dropout profile is kept
    np.testing.assert_array_equal(scan.valid[1:], [[1, 1, 0, 1], [1, 0, 1, 1]])
    assert scan.z[2, 3] == 1.33
    assert scan.meta["lines"].tolist() == [15, 16, 17]   # file lines of the profile rows


def test_gocator_profile_section_skips_intensity_rows(tmp_path):
    scan = io.read_scan(_write(tmp_path, "profiles.csv", GOCATOR_PROFILE))
    assert scan.meta["section"] == "Profile" and len(scan) == 2
    np.testing.assert_array_equal(scan.x[0], [-10.0, -9.5, -9.0])
    np.testing.assert_array_equal(scan.y, [0.0, 0.2])
    np.testing.assert_array_equal(scan.valid, [[1, 1, 0], [1, 0, 1]])
    assert scan.z[1, 2] == 2.9


def test_gocator_without_a_profile_section(tmp_path):
    path = _write(tmp_path, "info.csv", "Info\nCSV Version\n2\nEnd\n")
    with pytest.raises(DataError, match="without a Profile or Part section.*Info"):
        io.read_scan(path)


def test_metadata_lines_before_the_header_are_skipped(tmp_path):
    path = _write(tmp_path, "meta.csv", "Model,LJ-X8080\nRange,-10,10\nProfiles,2\n"
                                        "Y,-1.0,0.0,1.0\n0.0,3.0,3.1,3.2\n0.5,3.3,,3.5\n")
    scan = io.read_scan(path)
    np.testing.assert_array_equal(scan.x[0], [-1.0, 0.0, 1.0])
    assert scan.y.tolist() == [0.0, 0.5] and scan.meta["lines"].tolist() == [5, 6]


def test_rows_of_z_only_need_the_pitch(tmp_path):
    path = _write(tmp_path, "z.csv", "1.0,1.2,0.9,1.1\n1.0,1.3,,1.0\n")
    with pytest.raises(DataError, match="no header row of x positions.*--x-pitch") as info:
        io.read_scan(path)
    assert "row-per-profile" in str(info.value) and str(path) in str(info.value)
    scan = io.read_scan(path, x_pitch=0.5, x_offset=-1.0)
    np.testing.assert_array_equal(scan.x[0], [-1.0, -0.5, 0.0, 0.5])
    assert scan.z[0].tolist() == [1.0, 1.2, 0.9, 1.1] and not scan.valid[1, 2]


@pytest.mark.parametrize("text, message", [
    ("y,0,1,2\n0,1,2\n", "line 2: 2 values where the header has 3 x positions"),
    ("y,0,2,1\n0,1,2,3\n", "no header row of x positions"),
    ("y,0,1,2\n0,1,zz,3\n", "line 2, value 2: 'zz' is not a number"),
    ("y,0,1,2\n", "header only"),
    ("y,0,1,2\n0,,,\n", "every z is a dropout"),
])
def test_bad_rows_name_the_line_and_the_layout(tmp_path, text, message):
    with pytest.raises(DataError, match=message) as info:
        io.read_scan(_write(tmp_path, "bad.csv", text))
    assert "bad.csv" in str(info.value)


def test_units_scale_and_guard(tmp_path):
    path = _write(tmp_path, "um.csv", "x,0,5000,10000\n0,100,200,300\n")
    with pytest.raises(DataError, match="micrometres"):
        io.read_scan(path)
    scan = io.read_scan(path, units="um")
    np.testing.assert_allclose(scan.x[0], [0.0, 5.0, 10.0])
    np.testing.assert_allclose(scan.z[0], [0.1, 0.2, 0.3])


def test_a_planted_profile_round_trips_exactly(tmp_path):
    """x and z written with 6 decimals come back exactly; the dropouts are the planted ones."""
    truth = [make_profile("poly2", n_points=400, width=20.0, dropouts=2, rng=k) for k in range(3)]
    rows = ["y," + ",".join(f"{x:.6f}" for x in truth[0].x)]
    for k, p in enumerate(truth):
        rows.append(f"{0.1 * k:.1f}," + ",".join(f"{z:.6f}" if v else "-99999"
                                                 for z, v in zip(p.z, p.valid)))
    scan = read_profiler_csv(_write(tmp_path, "sweep.csv", "\n".join(rows) + "\n"))
    for k, p in enumerate(truth):
        np.testing.assert_array_equal(scan.valid[k], p.valid)
        np.testing.assert_array_equal(scan.z[k][p.valid], np.round(p.z[p.valid], 6))
    np.testing.assert_array_equal(scan.x[0], np.round(truth[0].x, 6))


def test_sniffing_and_layout_override(tmp_path):
    xz = _write(tmp_path, "p.csv", "x,z\n0,1\n1,1.1\n2,1.2\n")
    long = _write(tmp_path, "l.csv", "profile,x,z\n0,0,1\n0,1,1.1\n1,0,1\n1,1,1.2\n")
    rows = _write(tmp_path, "r.csv", "y,0,1,2\n0,1,1.1,1.2\n")
    assert [sniff_csv_layout(p) for p in (xz, long, rows)] == ["xz", "long", "rows"]
    assert io.read_scan(xz).meta["layout"] == "xz" and len(io.read_scan(long)) == 2
    # a long file read as rows: its header 'profile,x,z' holds no x positions
    with pytest.raises(DataError, match="no header row of x positions"):
        io.read_scan(long, layout="rows")
    with pytest.raises(DataError, match="unknown CSV layout 'wide'"):
        io.read_scan(rows, layout="wide")
    with pytest.raises(DataError, match="only apply to the 'rows' CSV layout"):
        io.read_scan(xz, layout="xz", x_pitch=0.1)


@pytest.mark.parametrize("name", ["prof.txt", "scan.xyz", "noext"])
def test_unknown_suffix_lists_the_known_ones(tmp_path, name):
    path = _write(tmp_path, name, "x,z\n0,1\n1,2\n")
    with pytest.raises(DataError, match="use one of .csv, .npz, .json, .ply, .pcd") as info:
        io.read_scan(path)
    assert str(path) in str(info.value)


def test_units_do_not_apply_to_sick_json_and_layout_only_to_csv(tmp_path):
    from deburr_lab.paths import data_file

    sick = data_file("sick", "StripGroove_image_9.json")
    with pytest.raises(DataError, match="SICK JSON height maps are in mm"):
        io.read_scan(sick, units="m")
    with pytest.raises(DataError, match="--layout applies to .csv files only"):
        io.read_scan(sick, layout="rows")
    assert len(io.read_scan(sick, units="mm")) == 550
