"""The ``deburr-lab`` command line (also ``python -m deburr_lab``).

::

    deburr-lab profile IN.csv --model MODEL [--eps MM|auto] [--sensor=X,Z] [--tool-radius MM] [--seed N] --json OUT.json
    deburr-lab scan IN --model MODEL [same options] (--json OUT.json | --npz OUT.npz)
    deburr-lab profile|scan ... --plan PLAN          (per-region models; see deburr_lab.plan)
    deburr-lab report IN --plan PLAN --out DIR [--seed N] [--no-3d] [--no-json]

Bad input (missing, empty or malformed file, all dropouts, too few points, unknown model, bad
option) gives one line ``deburr-lab: error: <file>: <problem>`` on stderr and exit code 2, and no
output file: outputs are written to a temporary file in the same folder and renamed into place.
Same input and seed give byte-identical outputs.

Each subcommand is a pair of small functions, ``_add_<name>(subparsers)`` and ``_run_<name>(args)``,
listed in :data:`COMMANDS`; a new subcommand (``report``) or option (``--plan``) plugs in there.
Only numpy is imported at start-up; the pipeline (numba kernels) is imported by the subcommand.
"""
from __future__ import annotations

import argparse
import io as _io
import json
import os
import struct
import sys
import tempfile
import threading
import zipfile
import zlib
from pathlib import Path

__all__ = ["main", "build_parser", "COMMANDS", "write_atomic", "write_npz", "write_npz_to"]

PROG = "deburr-lab"
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 1


class _UsageError(Exception):
    """A command-line mistake (argparse's or ours): printed as one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block) that we turn into exit code 2."""

    def error(self, message):
        raise _UsageError(" ".join(str(message).split()))


def _sensor(text):
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, z = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--sensor must be two numbers X,Z in mm, got {text!r}") from None
    if not all(map(_finite, (x, z))):
        raise argparse.ArgumentTypeError(f"--sensor must be finite, got {text!r}")
    return (x, z)


def _finite(v):
    return v == v and v not in (float("inf"), float("-inf"))


_NO_AUTO = object()


def _mm_option(option, *, zero_ok=False, auto=_NO_AUTO):
    """An argparse type for a length in mm (finite, > 0 or >= 0), optionally also the word 'auto'."""
    words = "a number of mm" + ("" if auto is _NO_AUTO else " or 'auto'")
    bound = ">= 0" if zero_ok else "> 0 mm"

    def parse(text):
        if auto is not _NO_AUTO and text.strip().lower() == "auto":
            return auto
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be {words}, got {text!r}") from None
        if not (_finite(value) and (value >= 0 if zero_ok else value > 0)):
            raise argparse.ArgumentTypeError(f"{option} must be a finite number {bound}, got {text!r}")
        return value

    return parse


_eps = _mm_option("--eps", zero_ok=True, auto="auto")
_threshold = _mm_option("--threshold", auto=None)
_radius = _mm_option("--tool-radius")


def _seed(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"--seed must be a non-negative integer, got {text!r}")
    return value


def _add_fit_options(p):
    """Options shared by every subcommand that fits profiles."""
    p.add_argument("--model", default=None, metavar="MODEL",
                   help="line, poly1..poly6 (poly4: the paper's example), circle, ellipse, "
                        "superellipse, corner, or auto (model selection per profile)")
    p.add_argument("--eps", type=_eps, default="auto", metavar="MM|auto",
                   help="allowable boundary error in mm, or auto: 3 x max(1.4826 MAD of the inlier "
                        "residuals, 1 um sensor precision) (default auto)")
    p.add_argument("--sensor", type=_sensor, default=None, metavar="X,Z",
                   help="sensor position in profile coordinates, mm (write --sensor=X,Z for "
                        "negative X); default above the profile")
    p.add_argument("--threshold", type=_threshold, default=None, metavar="MM|auto",
                   help="RANSAC inlier distance in mm, or auto: 3 robust noise sigmas, widened when "
                        "the first fit keeps < 35 %% of the points (default auto)")
    p.add_argument("--tool-radius", type=_radius, default=3.0, metavar="MM",
                   help="cutter radius in mm (default 3: a 6 mm end mill)")
    p.add_argument("--seed", type=_seed, default=0, metavar="N", help="RANSAC seed (default 0)")
    p.add_argument("--plan", default=None, metavar="PLAN",
                   help="region plan (YAML/JSON): fit each region with its own model, eps, "
                        "sensor and cutter; replaces --model, --eps, --sensor, --tool-radius")


def _plan_of(args):
    """The ``--plan`` file loaded, or None; checks --plan / --model are not both or neither given."""
    from deburr_lab.errors import DataError

    if args.plan is None:
        if args.model is None:
            raise DataError(None, "one of --model or --plan is required")
        return None
    given = [opt for opt, on in (("--model", args.model is not None), ("--eps", args.eps != "auto"),
                                 ("--sensor", args.sensor is not None),
                                 ("--threshold", args.threshold is not None),
                                 ("--tool-radius", args.tool_radius != 3.0)) if on]
    if given:
        raise DataError(args.plan, f"{', '.join(given)} cannot be combined with --plan (the plan sets "
                          "these per region)")
    from deburr_lab.plan import load_plan

    return load_plan(args.plan)


def _fit_kwargs(args):
    return dict(model=args.model, eps=args.eps, sensor=args.sensor, tool_radius=args.tool_radius,
                threshold=args.threshold)


def _add_profile(sub):
    p = sub.add_parser("profile", help="one profile CSV (header x,z) -> JSON")
    p.add_argument("input", metavar="IN.csv")
    _add_fit_options(p)
    p.add_argument("--json", required=True, metavar="OUT.json", dest="json_out")
    return p


def _add_scan(sub):
    p = sub.add_parser("scan", help="a scan (long CSV profile,x,z / NPZ / SICK JSON) -> JSON or NPZ")
    p.add_argument("input", metavar="IN")
    _add_fit_options(p)
    out = p.add_mutually_exclusive_group(required=True)
    out.add_argument("--json", metavar="OUT.json", dest="json_out")
    out.add_argument("--npz", metavar="OUT.npz", dest="npz_out")
    return p


def _json_bytes(obj):
    return (json.dumps(obj, allow_nan=False, separators=(",", ":")) + "\n").encode("ascii")


def write_atomic(path, data):
    """Write ``data`` (bytes, or a callable ``data(fh)`` that writes to the open binary file) to
    ``path`` through a temporary file in the same folder + os.replace."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(f"output folder {str(folder)!r} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            if callable(data):
                data(fh)
            else:
                fh.write(data)
        # mkstemp makes the file private (0600); give it the permissions of a normal new file.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def write_npz(arrays):
    """``.npz`` bytes of ``{name: array}`` with fixed zip timestamps (np.savez stamps the clock).

    Members are stored uncompressed (``ZIP_STORED``, as ``np.savez`` does): deflating a scan's
    distances cost ~0.6 ms per profile, four times the rest of ``scan --npz``."""
    buf = _io.BytesIO()
    write_npz_to(buf, arrays)
    return buf.getvalue()


def write_npz_to(fh, arrays):
    """Write the :func:`write_npz` archive to the seekable binary file ``fh`` (same bytes).

    Each member is its ``.npy`` header, then the array's own memory (no copy); the CRC-32s
    (~2 GB/s) are computed in a second thread while the members are written (zlib and the
    file writes both release the GIL), and the local headers are patched at the end, as
    :mod:`zipfile` does for a seekable file. Arrays that are not C-contiguous, a file not at
    offset 0 and archives near the ZIP64 limit go through :mod:`zipfile` itself."""
    import numpy as np

    fmt = np.lib.format
    members = []
    for name, arr in arrays.items():
        arr = np.asarray(arr)
        if not arr.flags.c_contiguous or arr.dtype.hasobject:
            return _write_npz_zipfile(fh, arrays)
        head = _io.BytesIO()
        fmt.write_array_header_1_0(head, fmt.header_data_from_array_1_0(arr))
        fname = f"{name}.npy".encode("ascii") if f"{name}".isascii() else None
        if fname is None:
            return _write_npz_zipfile(fh, arrays)
        members.append((fname, head.getvalue(), memoryview(arr.reshape(-1)).cast("B")))
    total = sum(30 + len(n) + len(h) + d.nbytes for n, h, d in members)
    if fh.tell() != 0 or total * 1.05 > zipfile.ZIP64_LIMIT:
        return _write_npz_zipfile(fh, arrays)
    crcs = [0] * len(members)

    def crc_all():
        for k, (_, head, data) in enumerate(members):
            crcs[k] = zlib.crc32(data, zlib.crc32(head))

    worker = threading.Thread(target=crc_all, name="npz-crc32")
    worker.start()
    try:
        offsets = []
        for fname, head, data in members:
            offsets.append(fh.tell())
            fh.write(_zip_local_header(fname, 0, len(head) + data.nbytes))
            fh.write(head)
            fh.write(data)
    finally:
        worker.join()
    start_dir = fh.tell()
    for (fname, head, data), crc, off in zip(members, crcs, offsets):
        fh.seek(off)
        fh.write(_zip_local_header(fname, crc, len(head) + data.nbytes))
    fh.seek(start_dir)
    for (fname, head, data), crc, off in zip(members, crcs, offsets):
        size = len(head) + data.nbytes
        fh.write(struct.pack(zipfile.structCentralDir, zipfile.stringCentralDir, 20, _ZIP_SYSTEM,
                             20, 0, 0, zipfile.ZIP_STORED, 0, _ZIP_DOSDATE, crc, size, size,
                             len(fname), 0, 0, 0, 0, _ZIP_ATTR, off))
        fh.write(fname)
    end = fh.tell()
    fh.write(struct.pack(zipfile.structEndArchive, zipfile.stringEndArchive, 0, 0, len(members),
                         len(members), end - start_dir, start_dir, 0))
    fh.flush()


# What zipfile writes for ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0)), ZIP_STORED, mode 0644.
_ZIP_DOSDATE = (1980 - 1980) << 9 | 1 << 5 | 1
_ZIP_SYSTEM = 0 if sys.platform == "win32" else 3
_ZIP_ATTR = 0o644 << 16


def _zip_local_header(fname, crc, size):
    return struct.pack(zipfile.structFileHeader, zipfile.stringFileHeader, 20, 0, 0,
                       zipfile.ZIP_STORED, 0, _ZIP_DOSDATE, crc, size, size, len(fname), 0) + fname


def _write_npz_zipfile(fh, arrays):
    """:func:`write_npz_to` through :mod:`zipfile` (the reference for its bytes)."""
    import numpy as np

    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, arr in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_STORED
            info.external_attr = 0o644 << 16
            member = _io.BytesIO()
            np.lib.format.write_array(member, np.asarray(arr), allow_pickle=False)
            zf.writestr(info, member.getvalue())


def _run_profile(args):
    from deburr_lab.io import read_profile_csv
    from deburr_lab.pipeline import check_model_name, process_profile

    plan = _plan_of(args)
    if plan is not None:
        from deburr_lab.errors import DataError
        from deburr_lab.plan import fit_with_plan

        prof = read_profile_csv(args.input)
        result = fit_with_plan(prof.x, prof.z, prof.valid, plan, rng=args.seed)
        if not any(r.ok for r in result.regions):
            raise DataError(args.input, "no region could be fitted ("
                            + "; ".join(f"{r.name}: {r.summary['error']}" for r in result.regions)
                            + ")")
        write_atomic(args.json_out, _json_bytes(result.to_json_dict()))
        return 0
    check_model_name(args.model, args.input)
    prof = read_profile_csv(args.input)
    result = process_profile(prof.x, prof.z, prof.valid, rng=args.seed, source=args.input,
                             profile_id=prof.id, **_fit_kwargs(args))
    write_atomic(args.json_out, _json_bytes(result.to_json_dict()))
    return 0


def _scan_results(args):
    from deburr_lab.errors import DataError
    from deburr_lab.io import read_scan
    from deburr_lab.pipeline import check_model_name, process_scan

    check_model_name(args.model, args.input)
    scan = read_scan(args.input)
    if len(scan) == 0:
        raise DataError(args.input, "the scan has no profiles")
    results = list(process_scan(scan, rng=args.seed, source=args.input, **_fit_kwargs(args)))
    if not any(hasattr(r, "burrs") for r in results):
        reasons = sorted({r.message for r in results})
        raise DataError(args.input, f"no profile could be processed ({'; '.join(reasons[:3])})")
    return scan, results


def _run_scan(args):
    plan = _plan_of(args)
    if plan is not None:
        from deburr_lab.errors import DataError
        from deburr_lab.io import read_scan
        from deburr_lab.plan import fit_scan_with_plan

        scan = read_scan(args.input)
        if len(scan) == 0:
            raise DataError(args.input, "the scan has no profiles")
        result = fit_scan_with_plan(scan, plan, rng=args.seed)
        if not any(r.ok for p in result.profiles for r in p.regions):
            raise DataError(args.input, "no region of any profile could be fitted")
        if args.json_out:
            write_atomic(args.json_out, _json_bytes(result.to_json_dict()))
        else:
            arrays = result.arrays()
            write_atomic(args.npz_out, lambda fh: write_npz_to(fh, arrays))
        return 0
    if args.npz_out and _fast_model(args.model):
        arrays = _fast_scan_arrays(args)
        write_atomic(args.npz_out, lambda fh: write_npz_to(fh, arrays))
        return 0
    scan, results = _scan_results(args)
    if args.json_out:
        profiles = [{"profile": int(pid), **r.to_json_dict()} for pid, r in zip(scan.ids, results)]
        write_atomic(args.json_out, _json_bytes({"profiles": profiles}))
    else:
        arrays = _scan_arrays(scan, results)
        write_atomic(args.npz_out, lambda fh: write_npz_to(fh, arrays))
    return 0


def _fast_model(model):
    from deburr_lab.fastscan import FAST_MODELS

    return str(model).lower() in FAST_MODELS


def _fast_scan_arrays(args):
    """``scan --npz`` for the compiled families: :func:`deburr_lab.fastscan.scan_arrays` (the
    same arrays as :func:`_scan_arrays` of the pipeline's results, without the per-profile
    objects and the cutter path, which the NPZ does not carry)."""
    from deburr_lab.errors import DataError
    from deburr_lab.fastscan import _scan
    from deburr_lab.io import read_scan
    from deburr_lab.pipeline import check_model_name

    name = check_model_name(args.model, args.input)
    scan = read_scan(args.input)
    if len(scan) == 0:
        raise DataError(args.input, "the scan has no profiles")
    arrays, messages = _scan(scan, name, eps=args.eps, sensor=args.sensor,
                             threshold=args.threshold, rng=args.seed, source=args.input)
    if len(messages) == len(scan):
        reasons = sorted(set(messages))
        raise DataError(args.input, f"no profile could be processed ({'; '.join(reasons[:3])})")
    return arrays


def _scan_arrays(scan, results):
    import numpy as np

    n, m = scan.z.shape
    inlier = np.zeros((n, m), dtype=bool)
    burr = np.zeros((n, m), dtype=bool)
    distance = np.full((n, m), np.nan)
    model = np.full(n, "", dtype="<U12")
    r2, eps, pvalue = (np.full(n, np.nan) for _ in range(3))
    iterations = np.zeros(n, dtype=np.int64)
    present = np.zeros(n, dtype=bool)
    n_burrs = np.zeros(n, dtype=np.int64)
    for i, r in enumerate(results):
        if not hasattr(r, "burrs"):
            continue
        k = r.n_points
        inlier[i, :k] = r.inlier
        burr[i, :k] = r.burrs.mask
        distance[i, :k] = np.round(r.burrs.distance, 6)
        model[i] = r.model_name
        r2[i], eps[i], pvalue[i] = r.r2, r.burrs.eps, r.burrs.test.pvalue
        iterations[i] = r.iterations
        present[i] = r.burr_present
        n_burrs[i] = len(r.burrs.segments)
    return {"profile": np.asarray(scan.ids, dtype=np.int64), "inlier": inlier, "burr": burr,
            "distance_mm": distance, "model": model, "r2": r2, "eps_mm": eps,
            "iterations": iterations, "burr_present": present, "pvalue": pvalue,
            "n_burrs": n_burrs}


def _add_report(sub):
    p = sub.add_parser("report", help="a scan + region plan -> burr report folder (figures, "
                                      "CSV, HTML)")
    p.add_argument("input", metavar="IN")
    p.add_argument("--plan", required=True, metavar="PLAN", help="region plan (YAML/JSON)")
    p.add_argument("--out", required=True, metavar="DIR", help="report folder (created)")
    p.add_argument("--seed", type=_seed, default=0, metavar="N", help="RANSAC seed (default 0)")
    p.add_argument("--no-3d", action="store_true", help="skip the pyvista render scan3d.png")
    p.add_argument("--no-json", action="store_true", help="skip result.json (the scan --json "
                                                          "document)")
    return p


def _run_report(args):
    from deburr_lab.plan import load_plan
    from deburr_lab.report import make_report

    plan = load_plan(args.plan)
    report = make_report(args.input, plan, args.out, rng=args.seed, render3d=not args.no_3d,
                         write_json=not args.no_json)
    print(report.html)
    return 0


#: Subcommands: name -> (add_parser(subparsers), run(args) -> exit code).
COMMANDS = {
    "profile": (_add_profile, _run_profile),
    "scan": (_add_scan, _run_scan),
    "report": (_add_report, _run_report),
    "inspect": (lambda sub: __import__("deburr_lab.inspect.cli").inspect.cli.add_parser(sub),
                lambda args: __import__("deburr_lab.inspect.cli").inspect.cli.run(args)),
}


def build_parser():
    from deburr_lab import __version__

    parser = _Parser(prog=PROG, description="Burr detection and cutter paths from laser line "
                                            "profiles (RANSAC boundary fits, Applied Sciences 2022, 12, 4852).")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for add, _ in COMMANDS.values():
        add(sub)
    return parser


def _input_of(args):
    return getattr(args, "input", None)


def _one_line(text):
    return " ".join(str(text).split())


def _fail(message):
    print(f"{PROG}: error: {_one_line(message)}", file=sys.stderr)
    return EXIT_BAD_INPUT


def main(argv=None):
    """Entry point; returns the exit code (0 ok, 2 bad input or usage, 1 internal error)."""
    from deburr_lab.errors import DeburrLabError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as err:
        return _fail(err)
    where = _input_of(args)
    try:
        return COMMANDS[args.command][1](args)
    except DeburrLabError as err:
        path = getattr(err, "path", None) or where
        message = getattr(err, "message", None) or str(err)
        return _fail(f"{path}: {message}" if path else message)
    except FileNotFoundError as err:
        name = err.filename or where
        return _fail(f"{name}: no such file" if err.filename else f"{where}: {err}")
    except IsADirectoryError as err:
        return _fail(f"{err.filename or where}: is a directory, not a file")
    except (OSError, ValueError, UnicodeError) as err:
        return _fail(f"{where}: {err}")
    except Exception as err:       # a bug, not bad input: still one line, but say so
        if os.environ.get("DEBURR_LAB_DEBUG"):
            raise
        print(f"{PROG}: internal error: {where}: {type(err).__name__}: {_one_line(err)} "
              f"(set DEBURR_LAB_DEBUG=1 for a traceback)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
