"""Run the tasks of a batch on Dask: a local cluster of worker processes, or an existing one.

One Dask task is one scan (:func:`deburr_lab.batch.tasks.run_task`): a scan is seconds of
compiled work, so the scheduler's overhead (~1 ms a task) is nothing, and one scan per task keeps
a scan's profile-to-profile tracking in one process. The default cluster is
``distributed.LocalCluster`` with one single-threaded worker process per core (the kernels
release the GIL, but a process per core also keeps numpy's and numba's own threads from fighting
over the cores); ``scheduler="tcp://HOST:PORT"`` sends the same tasks to a running cluster
(``dask scheduler`` + ``dask worker`` on the machines, each with deburr_lab installed and the
input and output paths visible under the same names). ``scheduler="inprocess"`` runs the tasks
one after another in this process, without Dask (the reference the tests compare with).
"""
from __future__ import annotations

import logging
import os
from dataclasses import dataclass

from deburr_lab.batch.tasks import failed_row, run_task, verified_row
from deburr_lab.errors import DataError
from deburr_lab.progress import progress_bar

__all__ = ['run_tasks', 'BatchResult', 'INPROCESS', 'default_workers', 'local_cluster',
           'WORKER_CONFIG']

#: ``scheduler`` value that runs every task in this process, one after another.
INPROCESS = "inprocess"


@dataclass(frozen=True)
class BatchResult:
    """Rows in input order (``summary.csv``), and where they ran."""

    rows: tuple
    scheduler: str
    workers: int

    @property
    def failed(self):
        return [r for r in self.rows if r["status"] == "failed"]


#: Dask settings of the local cluster's workers. The statistical profiler (a sample of every
#: thread each 10 ms) and the GIL monitor (each 1 ms) feed the dashboard, which is not installed
#: here; on 2 cores they took the 2-worker batch from 1.86x to 1.70x the throughput of one
#: worker (benchmarks/bench_batch.py, 20 scans x 300 profiles, docs/batch.md).
WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                 "distributed.admin.system-monitor.gil.enabled": False}


def local_cluster(n):
    """A ``distributed.LocalCluster`` of ``n`` single-threaded worker processes with
    :data:`WORKER_CONFIG` (the nannies hand the configuration to the worker processes)."""
    import dask
    from distributed import LocalCluster

    with dask.config.set(WORKER_CONFIG):
        # ':0': the status page on a free port (a fixed one warns when another cluster holds
        # it; bokeh is not installed, so there is no dashboard behind it anyway)
        return LocalCluster(n_workers=int(n), threads_per_worker=1, processes=True,
                            dashboard_address=":0", silence_logs=logging.ERROR)


def default_workers():
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:     # not Linux
        return max(1, os.cpu_count() or 1)


def run_tasks(tasks, root, scheduler=None, workers=None, progress=None, resume=True):
    """Run every task (skipping verified ones) and return a :class:`BatchResult`.

    Parameters
    ----------
    tasks : sequence of ScanTask
    root : path
        The batch folder (exists).
    scheduler : str, optional
        None: a new ``distributed.LocalCluster`` on this machine (closed at the end);
        ``"tcp://HOST:PORT"``: an existing Dask scheduler; ``"inprocess"``: no Dask.
    workers : int, optional
        Worker processes of the local cluster (default :func:`default_workers`); not allowed
        with an existing scheduler, whose workers are what they are.
    progress : Reporter, bool or None
        One step per finished scan (:func:`deburr_lab.progress.progress_bar`).
    resume : bool
        Skip tasks whose output folder verifies (:func:`verified_row`).
    """
    tasks = list(tasks)
    rows = [verified_row(t, root) if resume else None for t in tasks]
    todo = [i for i, r in enumerate(rows) if r is None]
    bar = progress_bar(progress, len(tasks), unit="scan")
    bar.update(len(tasks) - len(todo))
    with bar:
        if scheduler == INPROCESS or not todo:      # no cluster to start for nothing
            if todo and workers is not None:
                raise DataError(None, f"workers do not apply with scheduler {INPROCESS!r}")
            for i in todo:
                rows[i] = run_task(tasks[i], root)
                bar.update(1)
            return BatchResult(tuple(rows), INPROCESS if todo else "none", 1 if todo else 0)
        with _client(scheduler, workers) as (client, where, n):
            from distributed import as_completed

            futures = {client.submit(run_task, tasks[i], str(root), pure=False,
                                     key=f"scan-{i}-{tasks[i].name}"): i for i in todo}
            for future in as_completed(futures):
                rows[futures[future]] = _result_of(future, tasks[futures[future]])
                bar.update(1)
    return BatchResult(tuple(rows), where, n)


def _result_of(future, task):
    """A task's row; a worker that died or a task Dask lost becomes a failed row too."""
    try:
        return future.result()
    except Exception as err:     # the worker process died (memory, a crash in compiled code)
        return failed_row(task, f"the Dask task failed: {type(err).__name__}: {err}")


class _client:
    """Context manager: (client, scheduler address or "local", workers) and clean-up."""

    def __init__(self, scheduler, workers):
        self.scheduler, self.workers = scheduler, workers
        self.cluster = self.client = None

    def __enter__(self):
        from distributed import Client

        if self.scheduler is None:
            n = int(self.workers or default_workers())
            self.cluster = local_cluster(n)
            self.client = Client(self.cluster)
            return self.client, "local", n
        if self.workers is not None:
            raise DataError(None, "--workers applies to the local cluster only; an existing "
                                  "scheduler's workers are started with `dask worker`")
        try:
            self.client = Client(self.scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as err:
            raise DataError(None, f"cannot reach the Dask scheduler {self.scheduler!r} "
                                  f"({type(err).__name__}: {err})") from None
        n = len(self.client.scheduler_info().get("workers", {}))
        return self.client, self.scheduler, n

    def __exit__(self, *exc):
        # closing restores the log level LocalCluster silenced, and a slow worker's shutdown
        # then logs at INFO/WARNING on stderr, after the batch's own summary: keep it quiet
        log = logging.getLogger("distributed")
        level = log.level
        log.setLevel(logging.ERROR)
        try:
            if self.client is not None:
                self.client.close()
            if self.cluster is not None:
                self.cluster.close()
        finally:
            log.setLevel(level)
