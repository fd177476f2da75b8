"""Many scans at once: each through the same command as by hand, on Dask (issue 16 req 1-2).

:func:`run_batch` expands the inputs (files, folders, glob patterns), runs one
:class:`ScanTask` per input into ``out/<input stem>/`` (atomically, skipping folders whose
manifest still verifies), and writes ``out/summary.csv``, ``out/summary.parquet`` and
``out/index.html``. The command line (``deburr-lab batch``) builds the tasks; see
:mod:`deburr_lab.batch.run` for where they run and ``docs/batch.md`` for clusters.
"""
from __future__ import annotations

import glob
import shutil
from pathlib import Path

from deburr_lab.batch.outputs import (
    PAGE,
    write_index,
    write_scan_page,
    write_summary_csv,
    write_summary_parquet,
)
from deburr_lab.batch.run import INPROCESS, BatchResult, default_workers, run_tasks
from deburr_lab.batch.tasks import (
    COLUMNS,
    MANIFEST,
    OUT,
    ScanTask,
    file_sha256,
    options_sha256,
    run_task,
    verified_row,
)
from deburr_lab.errors import DataError

__all__ = ['run_batch', 'expand_inputs', 'ScanTask', 'BatchResult', 'run_task', 'verified_row',
           'file_sha256', 'options_sha256', 'write_scan_page', 'default_workers', 'COLUMNS',
           'MANIFEST', 'OUT', 'PAGE', 'INPROCESS']

_GLOB_CHARS = set("*?[")


def expand_inputs(inputs, suffixes):
    """The scan files named by ``inputs``: files as given, folders as their files with one of
    ``suffixes`` (sorted), glob patterns as their matches (sorted); duplicates dropped.

    Raises
    ------
    DataError
        A path that does not exist, a pattern or folder that matches no scan file, no input
        at all, or two inputs whose stems are the same (their folders would collide).
    """
    found = []
    for item in inputs:
        item = str(item)
        if _GLOB_CHARS & set(item):
            matches = sorted(p for p in glob.glob(item, recursive=True) if Path(p).is_file())
            if not matches:
                raise DataError(item, "the pattern matches no file")
            found += matches
        elif Path(item).is_dir():
            matches = sorted(str(p) for p in Path(item).iterdir()
                             if p.is_file() and p.suffix.lower() in suffixes)
            if not matches:
                raise DataError(item, f"the folder holds no scan file ({', '.join(suffixes)})")
            found += matches
        elif Path(item).exists():
            found.append(item)
        else:
            raise DataError(item, "no such file")
    unique = list(dict.fromkeys(str(Path(p)) for p in found))
    if not unique:
        raise DataError(None, "no input scans")
    stems = {}
    for p in unique:
        stems.setdefault(Path(p).stem, []).append(p)
    clash = next((v for v in stems.values() if len(v) > 1), None)
    if clash:
        raise DataError(clash[0], f"inputs {', '.join(clash)} share the stem "
                                  f"{Path(clash[0]).stem!r}; each scan's folder is "
                                  "OUT/<input stem>/, so rename one")
    return unique


def _clean_leftovers(root):
    """Remove the temporary folders of a batch that was stopped (they never hold a result)."""
    for p in root.iterdir():
        if p.is_dir() and (p.name.startswith(".tmp-") or p.name.startswith(".old-")):
            shutil.rmtree(p, ignore_errors=True)


def run_batch(tasks, out, scheduler=None, workers=None, progress=None, resume=True,
              title=None):
    """Run ``tasks`` into the folder ``out`` and write its summary files.

    Parameters
    ----------
    tasks : sequence of ScanTask
    out : path
        The batch folder (created).
    scheduler, workers, progress, resume
        See :func:`deburr_lab.batch.run.run_tasks`.
    title : str, optional
        Title of ``index.html``.

    Returns
    -------
    BatchResult
    """
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    _clean_leftovers(root)
    result = run_tasks(tasks, root, scheduler=scheduler, workers=workers, progress=progress,
                       resume=resume)
    write_summary_csv(result.rows, root / "summary.csv")
    write_summary_parquet(result.rows, root / "summary.parquet")
    write_index(result.rows, root, title=title or f"Batch: {root.name}")
    return result
