"""Scans as NPZ (``x``, ``z`` (N, M), optional ``y``, ``ids``, ``counts``): fast reads of stored
members with their CRC checked.
"""
from __future__ import annotations

import zipfile
import zlib

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.io.csv import writer_args
from deburr_lab.io.scan import Scan
from deburr_lab.io.units import UNITS, check_path, unit_check, unit_scale

__all__ = ['read_scan_npz', 'write_scan_npz']


# Scans of at least this many points are checked by one compiled pass (numba); smaller ones by
# numpy (numba's import would cost more than the passes it saves).
_NPZ_KERNEL_MIN_POINTS = 200_000

_NPZ_KERNEL = []

def _npz_pass(x, z, counts, m, scale, valid):
    """One pass over a scan read from NPZ (compiled with numba; arrays (N, M) C-contiguous, ``x``
    and ``z`` owned by the reader): ``valid = isfinite(z) & isfinite(x) & (column < counts)``,
    ``z`` scaled in place where valid and NaN elsewhere, ``x`` scaled in place (``scale != 1``).

    Returns ``(n_valid, min x, max x, max |x|)`` over the valid points."""
    n = z.shape[0]
    nv = 0
    xlo = np.inf
    xhi = -np.inf
    for i in range(n):
        c = counts[i]
        for j in range(m):
            xv = x[i, j]
            zv = z[i, j]
            ok = j < c and np.isfinite(zv) and np.isfinite(xv)
            valid[i, j] = ok
            if ok:
                nv += 1
                xlo = min(xlo, xv)
                xhi = max(xhi, xv)
                z[i, j] = zv * scale
            else:
                z[i, j] = np.nan
            if scale != 1.0:
                x[i, j] = xv * scale
    return nv, xlo, xhi, max(abs(xlo), abs(xhi))

def _npz_kernel():
    if not _NPZ_KERNEL:
        try:
            from numba import njit
        except ImportError:  # numpy does the same in a few passes
            _NPZ_KERNEL.append(None)
        else:
            _NPZ_KERNEL.append(njit(cache=True, nogil=True)(_npz_pass))
    return _NPZ_KERNEL[0]

def warm_up():
    """Compile (or load from numba's cache) the NPZ reader's gather of large scans."""
    kernel = _npz_kernel()
    if kernel is not None:
        x = np.linspace(0.0, 1.0, 4)
        z = np.array([[0.0, np.nan, 1.0, 2.0]])
        kernel(np.tile(x, (1, 1)), z, np.full(1, 4, dtype=np.int64), 4, 1.0,
               np.empty(z.shape, dtype=bool))


def _read_npy_member(fh, zf, info):
    """The array of one stored (uncompressed) ``.npy`` member, read straight into its buffer
    (one read, the CRC-32 checked as :mod:`zipfile` does), or None when the member is another
    kind (compressed, encrypted, an object dtype): :func:`numpy.load` then reads it."""
    if info.compress_type != zipfile.ZIP_STORED or info.flag_bits & 0x1:
        return None
    fh.seek(info.header_offset)
    local = fh.read(30)
    if len(local) != 30 or local[:4] != b"PK\x03\x04":
        return None
    start = info.header_offset + 30 + int.from_bytes(local[26:28], "little") + \
        int.from_bytes(local[28:30], "little")
    fh.seek(start)
    fmt = np.lib.format
    version = fmt.read_magic(fh)
    if version == (1, 0):
        shape, fortran, dtype = fmt.read_array_header_1_0(fh)
    elif version == (2, 0):
        shape, fortran, dtype = fmt.read_array_header_2_0(fh)
    else:
        return None
    if dtype.hasobject:
        return None
    header = fh.tell() - start
    count = 1
    for s in shape:
        count *= s
    if header + count * dtype.itemsize != info.file_size:
        return None
    fh.seek(start)
    head = fh.read(header)
    arr = np.empty(count, dtype=dtype)
    raw = arr.view(np.uint8)
    if fh.readinto(raw) != raw.size:
        return None
    check = _CrcCheck(info.filename, raw, head, info.CRC)
    if fortran:
        return arr.reshape(shape[::-1]).transpose(), check
    return arr.reshape(shape), check

# Members of at least this many bytes have their CRC-32 computed in a thread of their own while
# the reader goes on (zlib releases the GIL): ~0.25 ms per MB that need not add up.
_CRC_THREAD_BYTES = 1 << 20

class _CrcCheck:
    """The CRC-32 check of one member's bytes (``head`` + ``raw``), run now or in a thread."""

    def __init__(self, name, raw, head, crc):
        self.name, self.ok = name, None
        if raw.size < _CRC_THREAD_BYTES:
            self.thread = None
            self._run(raw, head, crc)
        else:
            import threading

            self.thread = threading.Thread(target=self._run, args=(raw, head, crc),
                                           name="npz-crc", daemon=True)
            self.thread.start()

    def _run(self, raw, head, crc):
        self.ok = zlib.crc32(raw, zlib.crc32(head)) == crc

    def wait(self):
        """None when the bytes match, else zipfile's message."""
        if self.thread is not None:
            self.thread.join()
            self.thread = None
        return None if self.ok else f"Bad CRC-32 for file {self.name!r}"

def _load_npz(p):
    """``({key: array}, checks)`` of an NPZ archive whose members are all stored ``.npy`` files,
    read directly (one read each; ``checks``: their CRC-32 checks, see :class:`_CrcCheck`), else
    None: :func:`numpy.load` then reads the file (and words the error of a malformed one)."""
    checks = []
    try:
        with open(p, "rb") as fh:
            with zipfile.ZipFile(fh) as zf:
                arrays = {}
                for info in zf.infolist():
                    name = info.filename
                    if not name.endswith(".npy"):
                        break
                    got = _read_npy_member(fh, zf, info)
                    if got is None:
                        break
                    arrays[name[:-4]], check = got
                    checks.append(check)
                else:
                    return arrays, checks
    except Exception:
        pass
    for check in checks:
        check.wait()
    return None

def _crc_failure(checks):
    """zipfile's message for the first member whose CRC-32 does not match (None: all match)."""
    bad = None
    for check in checks:
        msg = check.wait()
        bad = bad or msg
    return bad

def read_scan_npz(path, units=None):
    """Read a scan from NPZ: ``z (N, M)`` (NaN = dropout), ``x (M,)`` or ``(N, M)``, ``y (N,)``.

    ``y`` is optional (NaN when absent). Optional keys written by :func:`write_scan_npz`:
    ``ids (N,)``, ``counts (N,)``. A ``z (M,)`` array is one profile. ``units`` as in
    :func:`read_profile_csv`.

    Returns
    -------
    Scan
        ``valid = isfinite(z) & isfinite(x)``; all-dropout profiles are kept, an all-dropout file
        is an error.
    """
    p = check_path(path)
    loaded = _load_npz(p)
    if loaded is None:
        try:
            with np.load(p, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
            raise DataError(path, f"not a readable NPZ archive ({exc})") from None
        return _scan_from_npz(path, arrays, units)
    arrays, checks = loaded
    # The CRC checks run beside the validation pass; a damaged member is the error to report
    # (as numpy.load would, before looking at the arrays) whatever else went wrong.
    try:
        scan = _scan_from_npz(path, arrays, units)
    except DataError:
        bad = _crc_failure(checks)
        if bad:
            raise DataError(path, f"not a readable NPZ archive ({bad})") from None
        raise
    bad = _crc_failure(checks)
    if bad:
        raise DataError(path, f"not a readable NPZ archive ({bad})")
    return scan

def _scan_from_npz(path, arrays, units):
    """:func:`read_scan_npz` from the archive's arrays (the reader's own: worked on in place)."""
    missing = [k for k in ("x", "z") if k not in arrays]
    if missing:
        raise DataError(path, f"missing key(s) {missing}; found {sorted(arrays)} "
                              f"(need x (M,) or (N, M), z (N, M), optional y (N,))")
    # The arrays are the reader's own (fresh from the file): they are worked on in place and
    # handed to the Scan without copies.
    try:
        z = np.asarray(arrays["z"], dtype=np.float64)
        x = np.asarray(arrays["x"], dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(path, "x and z must be numeric arrays") from None
    if z.ndim == 1:
        z = z[None, :]
    if z.ndim != 2 or z.size == 0:
        raise DataError(path, f"z must be a non-empty (N, M) array, got shape {arrays['z'].shape}")
    n, m = z.shape
    if x.shape == (m,):
        x = np.broadcast_to(x, (n, m))
    if x.shape != (n, m):
        raise DataError(path, f"shape mismatch: x {arrays['x'].shape} vs z {z.shape} "
                              f"(x must be (M,) or (N, M))")
    extras = {}
    for key in ("y", "ids", "counts"):
        if key in arrays:
            value = np.asarray(arrays[key]).reshape(-1)
            if value.shape != (n,):
                raise DataError(path, f"shape mismatch: {key} {arrays[key].shape}, expected ({n},)")
            extras[key] = value
    counts = extras.get("counts")
    if counts is not None:
        counts = counts.astype(np.int64)
        if np.any(counts < 0) or np.any(counts > m):
            raise DataError(path, f"counts must lie in [0, {m}]")
    pre = UNITS.get(units, 1.0) if units is not None else 1.0
    kernel = _npz_kernel() if z.size >= _NPZ_KERNEL_MIN_POINTS else None
    if kernel is not None:
        # (fresh arrays: only a broadcast x (M,), a read-only or a Fortran-order one is copied)
        z = np.ascontiguousarray(z)
        if not z.flags.writeable:
            z = z.copy()
        if not (x.flags.writeable and x.flags.c_contiguous):
            x = np.array(x, order="C")
        valid = np.empty((n, m), dtype=bool)
        cnt = counts if counts is not None else np.full(n, m, dtype=np.int64)
        n_valid, xlo, xhi, xabs = kernel(x, z, np.ascontiguousarray(cnt), m, pre, valid)
    else:
        valid = np.isfinite(z) & np.isfinite(x)
        if counts is not None:
            valid &= np.arange(m) < counts[:, None]
        n_valid = np.count_nonzero(valid)
    if n_valid < 2:
        raise DataError(path, "fewer than 2 valid points (all z are NaN?)")
    if kernel is not None:
        scale = unit_scale(path, None, None, units) if units is not None else \
            unit_check(path, float(xhi - xlo), float(xabs))
        # (x and z are already scaled by ``pre``, which is ``scale`` whenever no error was raised)
    else:
        scale = unit_scale(path, x, valid, units)
        z = np.where(valid, z * scale, np.nan)
        if scale != 1.0:
            x = x * scale
    y = extras.get("y")
    y = None if y is None else y.astype(np.float64) * scale
    return Scan._owned(x, z, valid, y=y, ids=extras.get("ids"), counts=counts,
                       source=str(path), meta={"reader": "scan_npz", "units": "mm",
                                               "scale_to_mm": scale})

def write_scan_npz(scan, path, compress=False):
    """Write a scan as NPZ: ``x, z (N, M)`` (NaN = dropout), ``y``, ``ids``, ``counts``."""
    scan, path = writer_args(scan, path)
    if not isinstance(scan, Scan):
        scan = Scan.from_profiles(scan if isinstance(scan, (list, tuple)) else [scan])
    save = np.savez_compressed if compress else np.savez
    with open(path, "wb") as fh:
        save(fh, x=np.asarray(scan.x), z=np.where(scan.valid, scan.z, np.nan),
             y=np.asarray(scan.y), ids=np.asarray(scan.ids), counts=np.asarray(scan.counts))
    return path
