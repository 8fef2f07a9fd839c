"""Executors: run a grid's tasks on local worker processes or on a Dask cluster.

Both take the detection tasks and the cell tasks (a tracking task names the detection it needs;
a pipeline's task needs none) and call ``on_done(task, status)`` as tasks finish. A tracking task
starts once its detection is stored, and ready cells go before the next detection. Results go to
the results store by the task itself, so the order in which tasks finish never changes what is
written: same data, same results, whatever the executor or the number of workers.

``local``: worker processes of our own rather than ``concurrent.futures``, because a task that
hangs must be stopped: the worker running it is killed at the timeout, the task recorded as
``timeout``, and a fresh worker takes its place. A worker that dies (a plugin's segfault or
``os._exit``) costs only its task, recorded as ``failed``. A task's time limit counts from when
its worker is ready (a spawned worker first imports its libraries). A task that cannot store its
result (the disk is full) stops the run with that error and its path: nothing after it could be
stored either.

``dask``: the same tasks on a ``distributed`` scheduler. A Dask worker cannot be killed from the
client, so there a task runs in a thread of the worker and is recorded as ``timeout`` when it
overruns; the thread of a plugin that truly hangs keeps that worker slot busy until it returns
(restart the cluster's workers afterwards).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.connection import wait
from typing import Any

from stella_bench._validation import check_choice
from stella_bench._workers import children_ignore_interrupts, init_worker
from stella_bench.grid.tasks import DetectTask, PipelineTask, TrackTask, execute, record_timeout

__all__ = ["EXECUTORS", "check_executor", "dask_client", "run_dask", "run_local"]

EXECUTORS = ("local", "dask")
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")

OnDone = Callable[[Any, str], None]


def check_executor(executor: str, scheduler: str | None) -> None:
    """Refuse an unknown executor, or a scheduler address without the dask executor."""
    check_choice("executor", executor, EXECUTORS)
    if scheduler is not None and executor != "dask":
        raise ValueError("--scheduler needs --executor dask")


@contextlib.contextmanager
def _one_thread_per_worker() -> Iterator[None]:
    """Children inherit single-threaded numeric libraries: N workers on N cores, not N x N threads."""
    saved = {var: os.environ.get(var) for var in _THREAD_VARS}
    for var in _THREAD_VARS:
        os.environ.setdefault(var, "1")
    try:
        yield
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


_READY = "ready"
_READY_TIMEOUT_S = 120.0


def _worker_main(conn, parent_pid: int) -> None:  # pragma: no cover - runs in the child process
    init_worker(parent_pid)
    import stella_bench.metrics  # noqa: F401 - imported before the first task, so its clock starts clean

    try:
        conn.send(_READY)
    except (BrokenPipeError, OSError):
        return
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        try:
            result = execute(task)["status"]
        except BaseException as exc:  # the store itself failed (disk full, ...): the parent stops
            result = _store_error(exc)
        try:
            conn.send(result)
        except (BrokenPipeError, OSError):
            return


def _store_error(exc: BaseException) -> tuple:
    """What a worker reports when a task could not store its result (a plugin's failures are
    stored, so this is the disk: full, read-only, ...): enough for the parent to raise it again."""
    if isinstance(exc, OSError):
        return ("store-error", exc.errno, exc.strerror or str(exc), exc.filename)
    return ("store-error", None, f"{type(exc).__name__}: {exc}", None)


def _raise_store_error(status: Any) -> None:
    """Raise the `_store_error` a worker sent (a run cannot go on when results cannot be written)."""
    if not isinstance(status, tuple):
        return
    _, code, reason, filename = status
    if code is None and filename is None:
        raise RuntimeError(f"a worker could not store its result: {reason}")
    raise OSError(code, reason, filename)


class _Worker:
    def __init__(self, ctx) -> None:
        self.conn, child = ctx.Pipe()
        with _one_thread_per_worker(), children_ignore_interrupts():
            # Not a daemon: a plugin may start processes of its own. Workers are stopped explicitly.
            self.process = ctx.Process(target=_worker_main, args=(child, os.getpid()), daemon=False)
            self.process.start()
        child.close()
        self.task: Any = None
        self.started = 0.0
        self.ready = False

    def give(self, task) -> None:
        # A task's time limit counts from when the worker can start it: a spawned worker first
        # imports numpy, numba and the metrics (seconds on a busy machine), and says when it has.
        if not self.ready:
            with contextlib.suppress(EOFError, OSError):  # a worker dead at start fails its task below
                if self.conn.poll(_READY_TIMEOUT_S):
                    self.conn.recv()
            self.ready = True
        self.task, self.started = task, time.monotonic()
        self.conn.send(task)

    def stop(self, kill: bool = False) -> None:
        if kill:
            self.process.kill()
        else:
            with contextlib.suppress(OSError, BrokenPipeError):
                self.conn.send(None)
        self.process.join(timeout=5)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.conn.close()


class _Schedule:
    """A tracking task becomes ready when its detection is stored, and ready cells go before the
    next detection: each detection's cells run soon after it, so only a few detection caches are
    waiting at any time (all of them, were every detection run first: 30 GB for the full abc
    test split, which ``run --keep scores`` then deletes one by one as their cells are stored)."""

    def __init__(self, detections: Sequence[DetectTask], cells: Sequence[TrackTask | PipelineTask]) -> None:
        pending = {d.path for d in detections}
        self.detections: deque = deque(detections)
        self.cells: deque = deque()
        self.waiting: dict[str, list[TrackTask]] = {}
        for cell in cells:
            if getattr(cell, "detection_path", None) in pending:  # a PipelineTask needs none
                self.waiting.setdefault(cell.detection_path, []).append(cell)
            else:
                self.cells.append(cell)

    def __bool__(self) -> bool:
        return bool(self.cells or self.detections)

    def next(self):
        """The task to start now (call only while the schedule is true)."""
        return self.cells.popleft() if self.cells else self.detections.popleft()

    def finished(self, task) -> None:
        if isinstance(task, DetectTask):
            self.cells.extend(self.waiting.pop(task.path, []))


def run_local(
    detections: Sequence[DetectTask],
    cells: Sequence[TrackTask | PipelineTask],
    *,
    workers: int,
    timeout_s: float | None,
    on_done: OnDone,
) -> None:
    """Run the tasks on ``workers`` local processes (spawned: safe beside numba's and OpenMP's
    threads), stopping any task that runs longer than ``timeout_s``."""
    schedule = _Schedule(detections, cells)
    n_tasks = len(detections) + len(cells)
    if n_tasks == 0:
        return
    ctx = multiprocessing.get_context("spawn")
    pool = [_Worker(ctx) for _ in range(max(1, min(workers, n_tasks)))]
    try:
        while True:
            for worker in pool:
                if worker.task is None and schedule:
                    worker.give(schedule.next())
            busy = [w for w in pool if w.task is not None]
            if not busy:
                break
            wait_s = 1.0
            if timeout_s is not None:
                wait_s = max(0.01, min(wait_s, min(w.started + timeout_s for w in busy) - time.monotonic()))
            ready = wait([w.conn for w in busy], timeout=wait_s)
            for i, worker in enumerate(pool):
                if worker.task is None:
                    continue
                task = worker.task
                if worker.conn in ready:
                    try:
                        status = worker.conn.recv()
                    except (EOFError, OSError):  # the worker died with the task
                        worker.process.join(5)
                        code = worker.process.exitcode
                        record_timeout(task, 0, note=f"the worker process died (exit code {code})")
                        status = "failed"
                        worker.stop(kill=True)
                        pool[i] = _Worker(ctx)
                    else:
                        worker.task = None
                        _raise_store_error(status)
                elif timeout_s is not None and time.monotonic() - worker.started > timeout_s:
                    worker.stop(kill=True)
                    record_timeout(task, timeout_s)
                    status = "timeout"
                    pool[i] = _Worker(ctx)
                else:
                    continue
                schedule.finished(task)
                on_done(task, status)
    finally:
        for worker in pool:
            worker.stop(kill=worker.task is not None)


def _execute_with_deadline(
    task, timeout_s: float | None, *_dependencies
) -> str:  # pragma: no cover - on a Dask worker
    """A Dask task: `execute` in a thread, recorded as timeout when it overruns."""
    result: dict[str, str] = {}

    def target() -> None:
        try:
            result["status"] = execute(task)["status"]
        except BaseException as exc:
            result["status"] = _store_error(exc)

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        record_timeout(task, timeout_s)
        return "timeout"
    return result["status"]


@contextlib.contextmanager
def dask_client(scheduler: str | None, workers: int, connect_timeout_s: float = 10.0) -> Iterator[Any]:
    """A ``distributed`` client of the scheduler at ``scheduler``, or of a LocalCluster of
    ``workers`` single-threaded processes when no address is given (closed afterwards).

    Raises
    ------
    ValueError
        When the dask extra is missing, or the scheduler does not answer within the timeout.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ValueError(
            "the dask executor needs the optional extra: pip install 'stella-bench[dask]'"
        ) from None
    if scheduler is None:
        with _one_thread_per_worker():
            cluster = LocalCluster(
                n_workers=max(1, workers), threads_per_worker=1, processes=True, dashboard_address=None
            )
        try:
            with Client(cluster) as client:
                yield client
        finally:
            cluster.close()
        return
    try:
        client = Client(scheduler, timeout=connect_timeout_s)
    except (OSError, TimeoutError) as exc:
        raise ValueError(
            f"cannot reach the Dask scheduler at {scheduler} within {connect_timeout_s:g} s ({exc})"
        ) from None
    with client:
        yield client


def run_dask(
    detections: Sequence[DetectTask],
    cells: Sequence[TrackTask | PipelineTask],
    *,
    scheduler: str | None,
    workers: int,
    timeout_s: float | None,
    on_done: OnDone,
    connect_timeout_s: float = 10.0,
) -> None:
    """Run the tasks on a Dask cluster (`dask_client`). The results folder and the data set must
    be on a file system the workers share."""
    with dask_client(scheduler, workers, connect_timeout_s) as client:
        from distributed import as_completed

        by_detection, submitted = {}, {}
        for task in detections:
            future = client.submit(_execute_with_deadline, task, timeout_s, key=f"detect-{_key(task)}")
            by_detection[task.path] = future
            submitted[future] = task
        for task in cells:
            needs = getattr(task, "detection_path", None)  # a PipelineTask needs no detection
            deps = [by_detection[needs]] if needs in by_detection else []
            # Priority over the detections not yet started (Dask's default order is submission
            # order): a detection's cells run soon after it, as on the local pool.
            future = client.submit(
                _execute_with_deadline, task, timeout_s, *deps, key=f"cell-{_key(task)}", priority=1
            )
            submitted[future] = task
        for future in as_completed(list(submitted)):
            status = future.result()
            _raise_store_error(status)
            on_done(submitted[future], status)


def _key(task) -> str:
    """A Dask key unique to the task's result folder."""
    return os.path.basename(os.path.dirname(task.path)) + "/" + os.path.basename(task.path)
