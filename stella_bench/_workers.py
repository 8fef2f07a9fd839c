"""What every worker process of ours sets up first: it leaves Ctrl-C to its parent, and it ends
when its parent is gone.

Ctrl-C reaches the whole process group. The parent prints one line ("interrupted") and stops its
workers, so a worker that handled SIGINT itself would only add tracebacks. A worker whose parent
was killed (SIGKILL, the OOM killer) would otherwise go on writing files nobody collects and then
wait for work forever; it gets a SIGTERM of its own instead, which raises ``SystemExit`` so that a
file being written atomically is removed (see `_atomic`), and exits for good a moment later.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time

from tqdm import tqdm

__all__ = ["children_ignore_interrupts", "init_worker", "stop_processes"]

_POLL_S = 0.5
_GRACE_S = 3.0  # compiled calls of ours last milliseconds: the SystemExit comes well within it


_RETRY_S = 0.05


def _raise_system_exit(signum, frame):  # pragma: no cover - runs in the child process
    raise SystemExit(128 + signum)


def _resignal_lost_exit(unraisable) -> None:  # pragma: no cover - runs in the child process
    """``sys.unraisablehook`` of a worker. A SIGTERM that arrives while numba compiles runs its
    handler inside one of llvmlite's ctypes callbacks, where the SystemExit cannot propagate:
    Python would print "Exception ignored ..." and compile on. Signal again a moment later
    instead, so that the exit is raised in ordinary code; anything else is printed as usual."""
    if unraisable.exc_type is SystemExit:
        threading.Timer(_RETRY_S, os.kill, (os.getpid(), signal.SIGTERM)).start()
        return
    sys.__unraisablehook__(unraisable)


def _follow_parent(parent_pid: int) -> None:  # pragma: no cover - runs in the child process
    while os.getppid() == parent_pid:
        time.sleep(_POLL_S)
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(_GRACE_S)  # the main thread may be inside a long compiled call, or caught SystemExit
    os._exit(1)


def init_worker(parent_pid: int) -> None:  # pragma: no cover - runs in the child process
    """Ignore SIGINT, turn SIGTERM into ``SystemExit``, and exit once ``parent_pid`` is no longer
    this process's parent. Call first thing in a worker (``initializer=`` of a pool)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _raise_system_exit)
    sys.unraisablehook = _resignal_lost_exit
    # tqdm's default lock is a multiprocessing semaphore, made by the first bar (even a hidden
    # one); a worker stopped mid-sequence leaks it and the resource tracker warns on stderr at
    # exit. A worker draws no bar of its own: a thread lock is enough.
    tqdm.set_lock(threading.RLock())
    threading.Thread(target=_follow_parent, args=(parent_pid,), daemon=True, name="follow-parent").start()


@contextlib.contextmanager
def children_ignore_interrupts():
    """Start worker processes inside this block: they inherit SIGINT ignored through ``exec``, so a
    Ctrl-C while a spawned worker still imports its modules (before `init_worker` runs) cannot
    print a traceback there. The parent ignores SIGINT only while the block runs (process starts:
    milliseconds). Outside the main thread signals cannot be changed, and nothing is done."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def stop_processes(processes, timeout_s: float = 5.0) -> None:
    """SIGTERM each process (a `multiprocessing.Process`), wait up to ``timeout_s``, then SIGKILL."""
    processes = [p for p in processes if p.is_alive()]
    for p in processes:
        p.terminate()
    deadline = time.monotonic() + timeout_s
    for p in processes:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join()
