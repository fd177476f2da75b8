import base64
import hashlib
import json
import struct
from pathlib import Path

import numpy as np
import pytest

from deburr_lab import io
from deburr_lab.errors import DataError
from deburr_lab.io import csv as io_csv
from deburr_lab.io import npz as io_npz
from deburr_lab.io.scan import Profile, Scan
from deburr_lab.paths import data_file
from deburr_lab.sim.synthetic import make_profile, to_scan

# shape and pitch of each bundled SICK file: data/README.md (from the shared data README)
SICK = {
    "StripGroove": ((550, 648), 0.1012, 0.100),
    "AnalyzeHeightMap": ((750, 496), 0.2020, 0.200),
    "HighLowPoint": ((500, 648), 0.1012, 0.100),
    "EdgeMatcher3D": ((808, 800), 0.2156, 0.210),
}


@pytest.fixture(params=["numpy", "compiled"])
def parser(request, monkeypatch):
    """Run a CSV test through numpy's parser and through the compiled (numba) one."""
    if request.param == "compiled":
        pytest.importorskip("numba")
        monkeypatch.setattr(io_csv, "_KERNEL_MIN_CHARS", 0)
    else:
        monkeypatch.setattr(io_csv, "_KERNEL_MIN_CHARS", 10**15)
    return request.param


def sha(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def decode_sick_by_hand(path):
    """Range image decoded with json/base64/struct only (independent of deburr_lab.io)."""
    doc = json.loads(Path(path).read_text())
    objects = doc if isinstance(doc, list) else [doc]
    img = next(o["data"] for o in objects
               if o["class"] == "Image" and o["data"]["Data"]["ImageType"] == "uint16")
    d = img["Data"]
    raw = base64.b64decode(d["Pixels"]["data"])
    order = ">" if d["Pixels"]["endian"] == "big" else "<"
    n = d["Width"] * d["Height"]
    values = struct.unpack(f"{order}{n}H", raw)
    return img, d["Height"], d["Width"], values


# --------------------------------------------------------------------------- real files

@pytest.mark.parametrize("name", list(SICK))
def test_sick_reader_matches_independent_decode(name):
    path = data_file("sick", io.SICK_FILES[name])
    before = sha(path)
    scan = io.load_sick(name)
    assert sha(path) == before
    img, height, width, values = decode_sick_by_hand(path)
    shape, pitch_x, pitch_y = SICK[name]
    assert scan.z.shape == scan.x.shape == scan.valid.shape == shape == (height, width)
    assert len(scan) == height and scan.counts.tolist() == [width] * height
    assert scan.meta["units"] == "mm" and scan.meta["shape"] == shape
    np.testing.assert_allclose(np.diff(scan.x[0]), pitch_x, rtol=2e-3)
    np.testing.assert_allclose(np.diff(scan.y), pitch_y, rtol=2e-3)
    assert scan.x[0, 0] == pytest.approx(img["Origin"]["x"])
    n_zero = values.count(0)
    assert int((~scan.valid).sum()) == n_zero
    assert np.isnan(scan.z[~scan.valid]).all() and np.isfinite(scan.z[scan.valid]).all()
    # a few pixels by hand: z = Origin.z + value * PixelSize.z
    rng = np.random.default_rng(0)
    for k in rng.choice(height * width, 50, replace=False):
        r, c = divmod(int(k), width)
        if values[k]:
            expected = img["Origin"]["z"] + values[k] * img["PixelSize"]["z"]
            assert scan.z[r, c] == pytest.approx(expected, abs=1e-9)
        else:
            assert not scan.valid[r, c]


def test_sick_dropout_counts_reference():
    # counted once with the independent decoder above; also listed in data/README.md
    expected = {"StripGroove": 130223, "AnalyzeHeightMap": 159620, "HighLowPoint": 90761,
                "EdgeMatcher3D": 119801}
    for name, n in expected.items():
        assert int((~io.load_sick(name).valid).sum()) == n


def test_stripgroove_geometry_is_the_described_groove():
    # data/README.md: "~7 mm wide, ~12 mm deep rectangular groove"
    p = io.load_sick("StripGroove").profile(275)
    x, z = p.points.T
    low = z < np.median(z) - 5
    assert 6.0 < x[low].max() - x[low].min() < 8.0
    assert 11.0 < z.max() - z.min() < 14.0


def test_sick_encoder_values_and_meta():
    scan = io.load_sick("StripGroove")
    assert len(scan.meta["encoder"]) == 550
    assert scan.meta["pixel_size"]["z"] == pytest.approx(0.004545454)
    assert io.load_sick("AnalyzeHeightMap").meta["encoder"] is None
    assert io.load_sick("EdgeMatcher3D").meta["endian"] == "little"


def test_read_scan_dispatches_json_and_mesh_ply():
    scan = io.read_scan(data_file("sick", "HighLowPoint_image_4.json"))
    assert scan.meta["reader"] == "sick_json"
    path = data_file("cad", "SICK_Mesh_Hinge.ply")
    header = path.read_bytes()[:400].split(b"end_header")[0].decode("ascii", "replace")
    n_vertex = int(header.split("element vertex")[1].split()[0])
    before = sha(path)
    cloud = io.read_scan(path)
    assert sha(path) == before
    assert int(cloud.counts.sum()) == int(cloud.valid.sum()) == n_vertex == 8496
    for prof in list(cloud)[:50]:
        assert np.all(np.diff(prof.x) >= 0)
    assert cloud.meta["scan_axis"] == "y" and cloud.meta["bin_width"] > 0


@pytest.mark.parametrize("name", ["featuretype.STL", "angle_block.STL", "idler_riser.STL",
                                  "plate_holes.STL", "fandisk.obj", "SICK_Mesh_Hinge.ply"])
def test_bundled_cad_files_are_meshes(name):
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.load(data_file("cad", name), force="mesh")
    assert len(mesh.faces) > 500


# --------------------------------------------------------------------------- round trips

def test_profile_csv_round_trip_exact(tmp_path, parser):
    p = make_profile("circle", dropouts=3, burrs=1, rng=2)
    path = io.write_profile_csv(p, tmp_path / "p.csv")
    q = io.read_profile_csv(path)
    np.testing.assert_array_equal(q.x, p.x)
    np.testing.assert_array_equal(q.z, p.z)
    np.testing.assert_array_equal(q.valid, p.valid)
    assert q.n_valid == int(p.valid.sum()) and q.source == str(path)
    one = io.read_scan(path)
    assert len(one) == 1 and one.meta["reader"] == "profile_csv"
    np.testing.assert_array_equal(one.profile(0).z, p.z)


def test_scan_csv_round_trip_different_lengths(tmp_path, parser):
    profiles = [make_profile("line", n_points=n, dropouts=1, rng=n) for n in (60, 90, 75)]
    scan = to_scan(profiles)
    scan = Scan(scan.x, scan.z, scan.valid, y=scan.y, ids=[3, 7, 10], counts=scan.counts)
    path = io.write_scan_csv(scan, tmp_path / "s.csv")
    back = io.read_scan(path, y_pitch=0.5)
    assert back.ids.tolist() == [3, 7, 10] and back.counts.tolist() == [60, 90, 75]
    np.testing.assert_array_equal(back.z, scan.z)
    np.testing.assert_array_equal(back.x, scan.x)
    np.testing.assert_array_equal(back.y, [1.5, 3.5, 5.0])
    assert back.meta["rows"][1, 0] == 60 and back.meta["rows"][0, 60] == -1


def test_scan_csv_keeps_input_order_of_interleaved_rows(tmp_path, parser):
    path = tmp_path / "mixed.csv"
    path.write_text("profile,x,z\n2,5,1\n1,0,0\n2,3,2\n1,1,\n1,2,4\n2,4,3\n")
    scan = io.read_scan_csv(path)
    assert scan.ids.tolist() == [1, 2]
    np.testing.assert_array_equal(scan.x, [[0, 1, 2], [5, 3, 4]])
    np.testing.assert_array_equal(scan.valid, [[True, False, True], [True, True, True]])
    np.testing.assert_array_equal(scan.meta["rows"], [[1, 3, 4], [0, 2, 5]])
    np.testing.assert_array_equal(scan.meta["lines"], [2, 3, 4, 5, 6, 7])


def test_real_scan_through_every_writer_and_reader(tmp_path):
    real = io.load_sick("HighLowPoint")
    part = Scan(real.x[:60], real.z[:60], real.valid[:60], y=real.y[:60], ids=real.ids[:60])
    csv = io.read_scan(io.write_scan_csv(part, tmp_path / "hl.csv"), y_pitch=0.1000000014901161)
    npz = io.read_scan(io.write_scan_npz(part, tmp_path / "hl.npz"))
    ply = io.read_scan(io.write_point_cloud(part, tmp_path / "hl.ply"))
    for back in (csv, npz):
        np.testing.assert_array_equal(back.z, part.z)
        np.testing.assert_array_equal(back.x, part.x)
        np.testing.assert_array_equal(back.valid, part.valid)
    np.testing.assert_allclose(csv.y, part.y)
    assert int((~npz.valid).sum()) == int((~part.valid).sum()) > 0
    per_row = part.valid.sum(axis=1)
    # a cloud has no empty profiles: rows without points vanish, bin index = row (y from 0)
    assert ply.ids.tolist() == np.flatnonzero(per_row).tolist()
    assert ply.counts.tolist() == per_row[per_row > 0].tolist()
    np.testing.assert_array_equal(ply.z[ply.valid], part.z[part.valid])  # rows already x-sorted


def test_compiled_parser_equals_python_float(monkeypatch):
    pytest.importorskip("numba")
    rng = np.random.default_rng(1)
    values = np.concatenate([rng.normal(0, 10, 400), rng.normal(0, 1e-3, 100),
                             10.0 ** rng.uniform(-30, 30, 100) * rng.choice([-1, 1], 100),
                             [0.0, -0.0, 1e22, 1e23, 2.0 ** 53 + 2, 5e-324]]).tolist()
    formats = [repr, "{:.3f}".format, "{:.10g}".format, "{:e}".format, "{:+.6E}".format,
               " {:.4f} ".format, "{:.20f}".format, "{:.0f}.".format, "{:.17e}".format]
    for fmt in formats:
        cells = [fmt(v) for v in values]
        rows = [f"{k % 7},{cells[k]},{cells[-k - 1]}" for k in range(len(cells))]
        rows[:5] = ["1,2.5,", "1,.5,nan", "1,5.,NaN", "2,007,-nan", "3, -0 ,1E5"]
        expected = np.array([[float(c) if c.strip() else np.nan for c in r.split(",")]
                             for r in rows])
        parsed = io_csv._parse_with_kernel("\n".join(rows), 3)
        assert parsed is not None, fmt
        got, lines = parsed
        np.testing.assert_array_equal(got, expected)  # bit for bit (NaN == NaN here)
        finite = np.isfinite(expected)
        np.testing.assert_array_equal(np.signbit(got[finite]), np.signbit(expected[finite]))
        np.testing.assert_array_equal(lines, np.arange(len(rows)))
    for bad in ["1,2,3\n1,2", "1,2,3,4", "1,e5,3", "1,2,1e", "1,--2,3", "1,2,3x", ",1,2",
                "1,inf,2"]:
        assert io_csv._parse_with_kernel(bad, 3) is None, bad


def test_all_dropout_profile_inside_a_scan_is_kept(tmp_path, parser):
    path = tmp_path / "s.csv"
    path.write_text("profile,x,z\n0,0,1\n0,1,2\n1,0,\n1,1,nan\n")
    scan = io.read_scan_csv(path)
    assert scan.profile(1).n_valid == 0 and scan.profile(1).n_points == 2
    assert scan.profile(0).n_valid == 2


def test_csv_tolerates_header_case_whitespace_crlf_blank_lines_and_bom(tmp_path, parser):
    path = tmp_path / "p.csv"
    path.write_bytes(b"\xef\xbb\xbf\r\n  X , Z \r\n0,1\r\n\r\n1, 2\r\n2,\r\n3,NaN\r\n4,5\r\n\r\n")
    p = io.read_profile_csv(path)
    np.testing.assert_array_equal(p.x, [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(p.valid, [True, True, False, False, True])


def test_npz_round_trip_and_1d_x(tmp_path):
    scan = to_scan([make_profile("poly3", n_points=n, dropouts=2, rng=n) for n in (200, 150)],
                   y=[0.25, 0.5])
    path = io.write_scan_npz(scan, tmp_path / "s.npz")
    back = io.read_scan(path)
    for name in ("x", "z", "valid", "y", "ids", "counts"):
        np.testing.assert_array_equal(getattr(back, name), getattr(scan, name))
    x = np.linspace(0, 10, 5)
    z = np.array([[1, 2, np.nan, 4, 5], [1, 1, 1, 1, 1.0]])
    np.savez(tmp_path / "plain.npz", x=x, z=z)
    plain = io.read_scan_npz(tmp_path / "plain.npz")
    assert plain.x.shape == (2, 5) and int((~plain.valid).sum()) == 1 and np.isnan(plain.y).all()
    assert io.write_scan_npz(tmp_path / "swapped.npz", scan).exists()  # (path, scan) also works


def test_npz_large_scan_round_trip(tmp_path):
    n, m = 1000, 3200
    z = np.random.default_rng(0).normal(size=(n, m))
    scan = Scan(np.linspace(-16, 16, m), z, np.ones((n, m), bool), y=np.arange(n) * 0.1)
    path = io.write_scan_npz(scan, tmp_path / "big.npz")
    back = io.read_scan_npz(path)
    assert back.z.shape == (n, m)
    np.testing.assert_array_equal(back.z, scan.z)
    np.testing.assert_array_equal(back.y, scan.y)


@pytest.mark.parametrize("suffix", ["ply", "pcd"])
@pytest.mark.parametrize("axis", ["y", "x"])
def test_point_cloud_round_trip(tmp_path, suffix, axis):
    scan = to_scan([make_profile("circle", n_points=120, dropouts=1, rng=k) for k in range(4)],
                   y=[0.0, 0.2, 0.4, 0.6])
    path = io.write_point_cloud(scan, tmp_path / f"c.{suffix}", scan_axis=axis)
    back = io.read_scan(path, scan_axis=axis)
    assert back.meta["bin_width"] == pytest.approx(0.2)
    np.testing.assert_allclose(back.y, scan.y, atol=1e-6)
    assert back.counts.tolist() == [int(p.valid.sum()) for p in scan]
    tol = 1e-12 if suffix == "ply" else 1e-5  # open3d writes PCD as float32
    for a, b in zip(scan, back):
        np.testing.assert_allclose(b.x, a.x[a.valid], atol=tol * 40, rtol=tol)
        np.testing.assert_allclose(b.z, a.z[a.valid], atol=tol * 40, rtol=tol)


def test_point_cloud_explicit_bin_width_groups_jittered_rows(tmp_path):
    rng = np.random.default_rng(3)
    pts = []
    for k in range(5):
        xs = rng.uniform(-5, 5, 40)
        pts.append(np.column_stack((xs, k * 1.0 + rng.uniform(-0.05, 0.05, 40), xs ** 2)))
    o3d = pytest.importorskip("open3d")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.vstack(pts)))
    o3d.io.write_point_cloud(str(tmp_path / "j.ply"), cloud)
    scan = io.read_point_cloud(tmp_path / "j.ply", bin_width=1.0)
    assert len(scan) == 5 and scan.counts.tolist() == [40] * 5
    for prof in scan:
        assert np.all(np.diff(prof.x) > 0)
        np.testing.assert_allclose(prof.z, prof.x ** 2)


def test_unit_conversion(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("x,z\n0.001,0.002\n0.011,0.003\n0.021,0.001\n")
    with pytest.raises(DataError, match="looks like metres"):
        io.read_profile_csv(path)
    p = io.read_profile_csv(path, units="m")
    np.testing.assert_allclose(p.x, [1, 11, 21])
    np.testing.assert_allclose(p.z, [2, 3, 1])
    um = tmp_path / "um.csv"
    um.write_text("x,z\n0,100\n16000,200\n32000,300\n")
    with pytest.raises(DataError, match="micrometres"):
        io.read_profile_csv(um)
    np.testing.assert_allclose(io.read_profile_csv(um, units="um").x, [0, 16, 32])
    assert io.read_profile_csv(um, units="mm").x[-1] == 32000
    with pytest.raises(DataError, match="unknown units"):
        io.read_profile_csv(um, units="inch")


# --------------------------------------------------------------------------- bad input

CSV_CASES = [
    ("empty", b"", "empty file"),
    ("blank", b"\n \n\t\n", "empty file"),
    ("header only", b"x,z\n", "header only"),
    ("wrong header", b"x,y\n1,2\n2,3\n", "header must be 'x,z'"),
    ("scan header", b"profile,x,z\n0,1,2\n0,2,3\n", "header must be 'x,z'"),
    ("quoted header", b'"x","z"\n1,2\n2,3\n', "header must be"),
    ("non-numeric z", b"x,z\n1,2\n3,abc\n4,5\n", "line 3, column 'z': 'abc' is not a number"),
    ("non-numeric x", b"x,z\n1,2\n2,3\nfoo,3\n", "line 4, column 'x'"),
    ("empty x", b"x,z\n1,2\n,3\n4,5\n", "line 3, column 'x'"),
    ("nan x", b"x,z\n1,2\nnan,3\n4,5\n", "line 3, column 'x'"),
    ("inf z", b"x,z\n1,2\n2,inf\n4,5\n", "line 3, column 'z': infinite"),
    ("three columns", b"x,z\n1,2\n1,2,3\n", "line 3: expected 2 columns"),
    ("one column", b"x,z\n1\n2\n", "line 2: expected 2 columns"),
    ("NUL bytes", b"x,z\n1,2\x00\x00\n", "NUL bytes"),
    ("PNG junk", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "NUL bytes"),
    ("latin-1", b"x,z\n1,2\n2,3\xe9\n", "not UTF-8"),
    ("all NaN", b"x,z\n1,nan\n2,\n3,NaN\n", "every z is a dropout"),
    ("one point", b"x,z\n1,2\n", "only one valid point"),
    ("one valid point", b"x,z\n1,2\n2,\n3,\n", "only one valid point"),
]


@pytest.mark.parametrize("case, content, message", CSV_CASES, ids=[c[0] for c in CSV_CASES])
def test_bad_profile_csv(tmp_path, parser, case, content, message):
    path = tmp_path / "bad.csv"
    path.write_bytes(content)
    with pytest.raises(DataError, match=message) as info:
        io.read_profile_csv(path)
    assert str(path) in str(info.value) and info.value.path == str(path)
    assert path.read_bytes() == content


SCAN_CSV_CASES = [
    ("empty", b"", "empty file"),
    ("header only", b"profile,x,z\n\n", "header only"),
    ("profile header", b"x,z\n1,2\n2,3\n", "header must be 'profile,x,z'"),
    ("non-numeric", b"profile,x,z\n0,1,2\n0,2,x2\n", "line 3, column 'z'"),
    ("non-integer id", b"profile,x,z\n0,1,2\n0.5,2,3\n", "line 3, column 'profile'"),
    ("wrong columns", b"profile,x,z\n0,1\n", "line 2: expected 3 columns"),
    ("all dropout", b"profile,x,z\n0,1,\n1,2,nan\n", "every z is a dropout"),
    ("junk", b"\x00\x01\x02\x03", "NUL bytes"),
]


@pytest.mark.parametrize("case, content, message", SCAN_CSV_CASES,
                         ids=[c[0] for c in SCAN_CSV_CASES])
def test_bad_scan_csv(tmp_path, parser, case, content, message):
    path = tmp_path / "bad.csv"
    path.write_bytes(content)
    reader = io.read_scan_csv if case == "profile header" else io.read_scan
    with pytest.raises(DataError, match=message) as info:
        reader(path)
    assert str(path) in str(info.value)


def _npz(tmp_path, **arrays):
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("case, make, message", [
    ("not a zip", lambda p: (p / "bad.npz").write_text("x,z\n1,2\n") and p / "bad.npz",
     "not a readable NPZ"),
    ("empty", lambda p: (p / "bad.npz").write_bytes(b"") or p / "bad.npz", "not a readable NPZ"),
    ("missing z", lambda p: _npz(p, x=np.arange(3.0)), r"missing key\(s\) \['z'\]"),
    ("x shape", lambda p: _npz(p, x=np.arange(4.0), z=np.ones((2, 3))), "shape mismatch: x"),
    ("y shape", lambda p: _npz(p, x=np.arange(3.0), z=np.ones((2, 3)), y=np.ones(3)),
     "shape mismatch: y"),
    ("all NaN", lambda p: _npz(p, x=np.arange(3.0), z=np.full((2, 3), np.nan)),
     "fewer than 2 valid"),
    ("empty z", lambda p: _npz(p, x=np.arange(0.0), z=np.ones((0, 0))), "non-empty"),
    ("strings", lambda p: _npz(p, x=np.array(["a", "b"]), z=np.ones((1, 2))), "numeric"),
    ("pickled", lambda p: _npz(p, x=np.array([None, 1], dtype=object), z=np.ones((1, 2))),
     "not a readable NPZ"),
], ids=lambda v: v if isinstance(v, str) else "")
def test_bad_npz(tmp_path, case, make, message):
    path = make(tmp_path)
    with pytest.raises(DataError, match=message) as info:
        io.read_scan_npz(path)
    assert str(path) in str(info.value)


def _sick_doc(values, image_type="uint16", endian="big", width=None):
    values = np.asarray(values)
    raw = values.astype(">u2" if endian == "big" else "<u2").tobytes()
    height, w = values.shape
    return [{"class": "Image", "data": {
        "PixelSize": {"x": 0.1, "y": 0.2, "z": 0.01}, "Origin": {"x": -1.0, "y": 0.0, "z": 5.0},
        "HandleZeroPixels": "MissingData",
        "Data": {"ImageType": image_type, "Width": width or w, "Height": height,
                 "Pixels": {"endian": endian, "data": base64.b64encode(raw).decode()}}}}]


def test_sick_synthetic_document(tmp_path):
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(_sick_doc([[0, 100, 200], [300, 0, 1]], endian="little")))
    scan = io.read_scan(path)
    np.testing.assert_allclose(scan.x[0], [-1.0, -0.9, -0.8])
    np.testing.assert_allclose(scan.y, [0.0, 0.2])
    np.testing.assert_allclose(scan.z, [[np.nan, 6.0, 7.0], [8.0, np.nan, 5.01]])
    assert scan.meta["encoder"] is None and not scan.meta["has_reflectance"]


@pytest.mark.parametrize("case, content, message", [
    ("empty", "", "empty file"),
    ("not json", "{'class': 'Image'", "not JSON"),
    ("no image", json.dumps([{"class": "SensorData", "data": {}}]), "no uint16 Image"),
    ("only uint8", json.dumps(_sick_doc([[1, 2]], image_type="uint8")), "no uint16 Image"),
    ("size mismatch", json.dumps(_sick_doc([[1, 2], [3, 4]], width=3)), "expected 2 x 2 x 3"),
    ("all zero", json.dumps(_sick_doc([[0, 0], [0, 0]])), "every pixel"),
    ("bad base64", json.dumps(_sick_doc([[1, 2]])).replace('"data": "', '"data": "@@'),
     "malformed SICK"),
], ids=lambda v: v if isinstance(v, str) and len(v) < 20 else "")
def test_bad_sick_json(tmp_path, case, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(DataError, match=message) as info:
        io.read_sick_json(path)
    assert str(path) in str(info.value)


def test_bad_point_clouds_and_formats(tmp_path):
    empty = tmp_path / "e.ply"
    empty.write_bytes(b"")
    with pytest.raises(DataError, match="empty file"):
        io.read_point_cloud(empty)
    junk = tmp_path / "j.pcd"
    junk.write_text("this is not a point cloud\n")
    with pytest.raises(DataError, match="no points"):
        io.read_scan(junk)
    other = tmp_path / "cloud.xyz"
    other.write_text("1 2 3\n")
    with pytest.raises(DataError, match="unknown scan format '.xyz'") as info:
        io.read_scan(other)
    assert str(other) in str(info.value)
    with pytest.raises(DataError, match=".ply or .pcd"):
        io.read_point_cloud(other)
    with pytest.raises(DataError, match="unknown scan format 'tiff'"):
        io.read_scan(other, format="tiff")
    with pytest.raises(DataError, match="scan_axis"):
        io.read_point_cloud(data_file("cad", "SICK_Mesh_Hinge.ply"), scan_axis="z")
    with pytest.raises(DataError, match="no such file"):
        io.read_scan(tmp_path / "missing.csv")
    with pytest.raises(DataError, match="unknown SICK sample"):
        io.load_sick("Nope")


# --------------------------------------------------------------------------- data model

def test_profile_and_scan_are_frozen_and_read_only():
    x = np.arange(5.0)
    z = np.array([0, 1, np.nan, 3, 4.0])
    p = Profile(x, z, np.isfinite(z))
    x[0] = 99  # the profile holds its own copy
    assert p.x[0] == 0 and p.n_points == 5 and p.n_valid == 4
    assert p.points.shape == (4, 2)
    with pytest.raises(ValueError):
        p.z[0] = 1
    with pytest.raises(AttributeError):
        p.y = 1.0
    scan = Scan(np.tile(x, (3, 1)), np.tile(z, (3, 1)), np.tile(np.isfinite(z), (3, 1)),
                counts=[5, 3, 0])
    assert [q.n_points for q in scan] == [5, 3, 0] and len(scan) == 3
    assert scan.profile(-3).n_points == 5
    with pytest.raises(IndexError):
        scan.profile(3)
    with pytest.raises(DataError, match="counts"):
        Scan(x[None], z[None], np.isfinite(z)[None], counts=[6])
    assert "n_profiles=3" in repr(scan)


def test_writers_do_not_touch_inputs_and_readers_do_not_write(tmp_path):
    p = make_profile("poly2", dropouts=1, rng=1)
    z_before = p.z.copy()
    path = io.write_profile_csv(p, tmp_path / "p.csv")
    np.testing.assert_array_equal(p.z, z_before)
    digest, mtime = sha(path), path.stat().st_mtime_ns
    for _ in range(2):
        io.read_profile_csv(path)
        io.read_scan(path)
    assert sha(path) == digest and path.stat().st_mtime_ns == mtime
    scan = to_scan([p, p])
    others = [io.write_scan_npz(scan, tmp_path / "s.npz"),
              io.write_scan_csv(scan, tmp_path / "s.csv"),
              io.write_point_cloud(scan, tmp_path / "s.pcd")]
    digests = [sha(f) for f in others]
    for f in others:
        io.read_scan(f)
    assert [sha(f) for f in others] == digests
    assert sorted(f.name for f in tmp_path.iterdir()) == ["p.csv", "s.csv", "s.npz", "s.pcd"]


@pytest.mark.slow
def test_large_long_csv_round_trip(tmp_path):
    n, m = 1000, 3200
    rng = np.random.default_rng(0)
    z = np.round(rng.normal(size=(n, m)), 6)
    z[:, 100:120] = np.nan
    scan = Scan(np.round(np.linspace(-16, 16, m), 4), z, np.isfinite(z))
    path = io.write_scan_csv(scan, tmp_path / "big.csv")
    back = io.read_scan_csv(path)          # the compiled parser path (file > 2 MB)
    np.testing.assert_array_equal(back.z, scan.z)


# ------------------------------------------------------------- NPZ reader: direct and compiled
def _npz_cases(tmp_path):
    rng = np.random.default_rng(5)
    n, m = 7, 50
    x = np.tile(np.linspace(-20.0, 20.0, m), (n, 1))
    z = rng.normal(size=(n, m))
    z[1, 3:9] = np.nan
    z[2, :] = np.nan
    x[3, 4] = np.inf
    z[4, 10] = -np.inf
    counts = np.array([m, m, m, 40, 0, 12, m])
    cases = {
        "full": dict(x=x, z=z, y=np.arange(n) * 0.5, ids=np.arange(n) + 3, counts=counts),
        "x row": dict(x=x[0], z=z),
        "float32": dict(x=x.astype(np.float32), z=z.astype(np.float32)),
        "fortran": dict(x=np.asfortranarray(x), z=np.asfortranarray(z)),
        "one profile": dict(x=x[0], z=z[0]),
        "metres": dict(x=x * 1e-3, z=z * 1e-3, y=np.arange(n) * 1e-3),
    }
    paths = {}
    for name, arrays in cases.items():
        paths[name] = tmp_path / f"{name}.npz"
        np.savez(paths[name], **arrays)
    paths["compressed"] = tmp_path / "compressed.npz"
    np.savez_compressed(paths["compressed"], **cases["full"])
    return paths


@pytest.mark.parametrize("units", [None, "mm", "m", "um"])
def test_npz_compiled_pass_equals_numpy(tmp_path, monkeypatch, units):
    for name, path in _npz_cases(tmp_path).items():
        raw = path.read_bytes()
        out = {}
        for label, limit in (("numpy", 10**12), ("kernel", 0)):
            monkeypatch.setattr(io_npz, "_NPZ_KERNEL_MIN_POINTS", limit)
            try:
                out[label] = io.read_scan_npz(path, units=units)
            except DataError as exc:
                out[label] = str(exc)
        a, b = out["numpy"], out["kernel"]
        assert path.read_bytes() == raw                     # the file is only read
        if isinstance(a, str):
            assert a == b, name
            continue
        assert a.meta == b.meta, name
        for key in ("x", "z", "valid", "y", "ids", "counts"):
            va, vb = getattr(a, key), getattr(b, key)
            assert va.dtype == vb.dtype and va.shape == vb.shape, (name, key)
            np.testing.assert_array_equal(va, vb, err_msg=f"{name} {key}")
            assert not vb.flags.writeable
        assert np.isnan(b.z[~b.valid]).all()


def test_npz_direct_read_equals_numpy_load(tmp_path, monkeypatch):
    for name, path in _npz_cases(tmp_path).items():
        got = io_npz._load_npz(path)
        with np.load(path) as data:
            ref = {k: data[k] for k in data.files}
        if name == "compressed":
            assert got is None                              # numpy.load reads it
            continue
        arrays, checks = got
        assert io_npz._crc_failure(checks) is None
        assert sorted(arrays) == sorted(ref)
        for key in ref:
            assert arrays[key].dtype == ref[key].dtype
            np.testing.assert_array_equal(arrays[key], ref[key])


@pytest.mark.parametrize("big", [False, True])
def test_npz_damaged_member_is_a_crc_error(tmp_path, monkeypatch, big):
    n, m = (300, 800) if big else (3, 40)           # big: the CRC runs in its own thread
    x = np.tile(np.linspace(0.0, 30.0, m), (n, 1))
    path = tmp_path / "s.npz"
    np.savez(path, x=x, z=np.zeros((n, m)))
    data = bytearray(path.read_bytes())
    at = bytes(data).rindex(b"z.npy")   # the central directory entry; the data is before it
    pos = bytes(data).index(np.zeros(8).tobytes() * 4, bytes(data).index(b"z.npy") + 100)
    assert pos < at
    data[pos + 3] ^= 0x10
    path.write_bytes(bytes(data))
    with pytest.raises(DataError, match="not a readable NPZ archive .Bad CRC-32 for file 'z.npy'"):
        io.read_scan_npz(path)


def test_scan_owned_takes_arrays_without_copies():
    x = np.tile(np.arange(5.0), (2, 1))
    z = np.ones((2, 5))
    v = np.ones((2, 5), bool)
    s = io.Scan._owned(x, z, v)
    assert s.x is x and s.z is z and s.valid is v and not z.flags.writeable
    # the public constructor still copies
    z2 = np.ones((2, 5))
    t = io.Scan(x, z2, v)
    assert t.z is not z2 and z2.flags.writeable
    with pytest.raises(DataError, match="shapes differ"):
        io.Scan._owned(np.zeros((2, 4)), np.ones((2, 5)), np.ones((2, 5), bool))
