"""Atomic, byte-stable output: a temporary file renamed into place, and NPZ archives with fixed
timestamps and stored (uncompressed) members.
"""
from __future__ import annotations

import io as _io
import os
import struct
import sys
import tempfile
import threading
import zipfile
import zlib
from pathlib import Path

__all__ = ['write_atomic', 'write_npz', 'write_npz_to']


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
