"""One scan of a batch: "run command X with these arguments into this folder", verified.

A :class:`ScanTask` names a command (``scan``, ``report``, ``inspect``), its arguments with the
placeholder :data:`OUT` where the output folder goes, and a ``runner`` that runs a command from
its arguments (the command line passes its own; the batch never imports the command line).
:func:`run_task` runs it into a temporary folder beside the final one, writes a manifest (sha256
of the input, of the options and of every file written) and renames the folder into place: a
batch that is stopped never leaves a half-written scan folder, and one started again skips the
scans whose manifest still verifies (:func:`verified_row`).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from deburr_lab.errors import DeburrLabError
from deburr_lab.progress import collect_summaries

__all__ = ['ScanTask', 'run_task', 'failed_row', 'verified_row', 'file_sha256', 'options_sha256', 'OUT',
           'MANIFEST', 'COLUMNS']

#: Placeholder for the scan's output folder in a task's arguments.
OUT = "{out}"

#: The manifest file in every finished scan folder.
MANIFEST = "manifest.json"

#: Columns of ``summary.csv`` (issue 16 req 1), in order.
COLUMNS = ("file", "sha256", "status", "error", "n_profiles", "n_fitted", "n_burrs",
           "max_height_mm", "seconds")

# Version of the manifest layout: a change makes earlier folders unverified (they rerun).
_MANIFEST_VERSION = 1

_CHUNK = 1 << 20


def file_sha256(path):
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(_CHUNK), b""):
            h.update(block)
    return h.hexdigest()


@dataclass(frozen=True)
class ScanTask:
    """What to run for one input.

    Parameters
    ----------
    input : str
        The scan file.
    name : str
        Name of its folder under the batch folder (the input's stem).
    command : str
        Command name, given to ``runner``.
    argv : tuple of str
        The command's arguments; :data:`OUT` stands for the output folder.
    runner : callable
        ``runner(command, argv) -> exit code``; raises on bad input.
    depends : tuple of str
        Other files the result depends on (a plan, a reference): their sha256 are part of the
        options checksum, so editing a plan reruns the scans.
    page : callable, optional
        ``page(folder, row) -> file name`` writes the scan's summary page when the command
        writes none (``report.html`` is the default name the index links).
    """

    input: str
    name: str
    command: str
    argv: tuple
    runner: object = field(repr=False)
    depends: tuple = ()
    page: object = field(default=None, repr=False)

    def options(self):
        """The JSON-able description of everything but the input that decides the output."""
        argv = [a for a in self.argv if a != self.input]
        return {"command": self.command, "argv": argv,
                "depends": {str(p): file_sha256(p) for p in self.depends},
                "manifest": _MANIFEST_VERSION}


def options_sha256(task):
    """Hex sha256 of :meth:`ScanTask.options` (canonical JSON)."""
    text = json.dumps(task.options(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _row(task, sha, status, error, summary, seconds):
    s = summary.to_dict() if summary is not None else {}
    return {"file": str(task.input), "sha256": sha, "status": status, "error": error,
            "n_profiles": s.get("n_profiles"), "n_fitted": s.get("n_fitted"),
            "n_burrs": s.get("n_burrs"), "max_height_mm": s.get("max_height_mm"),
            "seconds": round(float(seconds), 3), "folder": task.name}


def failed_row(task, error):
    """The row of a task that failed outside :func:`run_task` (a worker that died)."""
    return _row(task, None, "failed", _one_line(error), None, 0.0)


def _error_text(err):
    if isinstance(err, DeburrLabError):
        path, message = getattr(err, "path", None), getattr(err, "message", None) or str(err)
        return f"{path}: {message}" if path else message
    if isinstance(err, OSError):
        return f"{err.filename}: {err.strerror}" if err.filename else str(err)
    if isinstance(err, (ValueError, UnicodeError)):
        return str(err)
    return f"internal error: {type(err).__name__}: {err}"


def _one_line(text):
    return " ".join(str(text).split())


def run_task(task, root):
    """Run ``task`` into ``root/<task.name>/`` (atomically) and return its summary row.

    Parameters
    ----------
    task : ScanTask
    root : str or os.PathLike
        The batch folder (exists).

    Returns
    -------
    dict
        The ``summary.csv`` row (:data:`COLUMNS`); a failure is a row with ``status``
        ``"failed"`` and its ``error``, never an exception (the batch goes on).
    """
    start = time.perf_counter()
    root = Path(root)
    sha = None
    tmp = None
    try:
        sha = file_sha256(task.input)
        tmp = _private_dir(root, f".tmp-{task.name}-")
        _make_public(tmp)
        argv = [str(tmp) if a == OUT else a.replace(OUT, str(tmp)) for a in task.argv]
        with collect_summaries() as found:
            code = task.runner(task.command, argv)
        if code != 0:
            raise RuntimeError(f"{task.command} exited with code {code}")
        if not found:
            raise RuntimeError(f"{task.command} reported no summary (a batch command must end "
                               "with deburr_lab.progress.Reporter.finish(Summary(...)))")
        summary = found[-1]
        row = _row(task, sha, "ok", "", summary, time.perf_counter() - start)
        if task.page is not None:
            task.page(tmp, row)
        _write_manifest(tmp, task, sha, row)
        _move_into_place(tmp, root / task.name)
        return row
    except BaseException as err:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        if not isinstance(err, Exception):
            raise
        return _row(task, sha, "failed", _one_line(_error_text(err)), None,
                    time.perf_counter() - start)


def _private_dir(root, prefix):
    return Path(tempfile.mkdtemp(prefix=prefix, dir=root))


def _make_public(folder):
    # mkdtemp makes the folder private (0700); a scan folder gets a normal folder's permissions
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(folder, 0o777 & ~umask)


def _files_of(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")
                  if p.is_file() and p.name != MANIFEST)


def _write_manifest(folder, task, sha, row):
    manifest = {"input": str(task.input), "input_sha256": sha,
                "options_sha256": options_sha256(task), "options": task.options(),
                "files": {name: file_sha256(folder / name) for name in _files_of(folder)},
                "row": {k: v for k, v in row.items()}}
    data = json.dumps(manifest, indent=1, sort_keys=True) + "\n"
    (folder / MANIFEST).write_text(data, encoding="utf-8")


def _move_into_place(tmp, final):
    """Rename the finished ``tmp`` folder to ``final``; an older ``final`` (other options, an
    input that changed) is moved aside first and removed once the new one is in place."""
    old = None
    if final.exists():
        old = _private_dir(final.parent, f".old-{final.name}-")
        os.replace(final, old / final.name)
    os.replace(tmp, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def verified_row(task, root):
    """The row of an earlier run whose output folder is complete and still valid, else None.

    Valid: the manifest reads, the input's sha256 and the options' sha256 are those recorded,
    and every file it lists exists with its recorded sha256 (nothing missing, nothing edited).
    The row comes back with ``status`` ``"skipped"``."""
    folder = Path(root) / task.name
    try:
        manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
        if manifest.get("input_sha256") != file_sha256(task.input):
            return None
        if manifest.get("options_sha256") != options_sha256(task):
            return None
        files = manifest["files"]
        if sorted(files) != _files_of(folder):
            return None
        if any(file_sha256(folder / name) != digest for name, digest in files.items()):
            return None
        row = dict(manifest["row"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    row.update(file=str(task.input), status="skipped", folder=task.name)
    return row
