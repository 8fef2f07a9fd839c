"""`stella-bench generate` under faults: an unwritable folder, a full disk, a killed parent, Ctrl-C.
Each ends in one line (or none) and leaves no half-written file and no process behind."""

import contextlib
import os
import signal
import subprocess
import sys
import time

import pytest
from faults import alive, children, run_cli_with_file_limit, run_cli_with_memory_limit, unwritable_folder

from stella_bench.cli import main

TINY_SETS = ["--set", "width_px=96", "--set", "height_px=64", "--set", "n_particles=8"]
# Long enough that the workers are still busy when the test acts (a few seconds per sequence).
BUSY_SETS = ["--set", "duration_s=3", "--set", "n_particles=400"]


def test_an_unwritable_out_is_one_line_exit_2(tmp_path, capsys):
    out = unwritable_folder(tmp_path)
    assert main(["generate", "abc-ci", "--out", str(out), *TINY_SETS]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(out) in err and "Traceback" not in err
    assert "not permitted" in err or "Permission denied" in err


@pytest.mark.slow
@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_full_disk_is_one_line_exit_2_and_leaves_no_part_file(tmp_path, workers):
    out = tmp_path / "full"
    proc = run_cli_with_file_limit(
        100_000, "generate", "abc-ci", "--out", str(out), "--workers", workers, *TINY_SETS
    )
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip()
    assert "\n" not in line and "cannot write: File too large" in line and "seq_00" in line, line
    assert "Traceback" not in proc.stderr
    assert not list(out.glob(".*.part")) and not list(out.glob("*.h5")) and not out.exists()


@contextlib.contextmanager
def _interrupts_as_from_a_terminal():
    """Python's own SIGINT handler in this process while a child starts: a child inherits an
    ignored SIGINT (from whatever started the test process, or from an earlier test), and Python
    then leaves it ignored, so Ctrl-C would not reach `generate` at all."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _start_generate(tmp_path, *extra):
    # Output to files, not pipes: a worker that outlives its parent would hold a pipe open forever.
    with (
        open(tmp_path / "stdout", "w") as out,
        open(tmp_path / "stderr", "w") as err,
        _interrupts_as_from_a_terminal(),
    ):
        return subprocess.Popen(
            [
                sys.executable,
                "-m",
                "stella_bench",
                "generate",
                "abc-ci",
                "--out",
                str(tmp_path / "g"),
                *extra,
            ],
            stdout=out,
            stderr=err,
            start_new_session=True,  # its own process group, so the test can send it Ctrl-C
        )


def _kill_group(proc) -> None:
    """Whatever is left of the process group (so a failing test leaves no process behind)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)


def _wait_for_workers(proc, n: int, settle_s: float = 3.0, timeout_s: float = 60) -> set[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        # The pool's workers, not the resource tracker: they run the spawn entry with a pipe.
        workers = {pid for pid in children(proc.pid) if b"spawn_main" in _cmdline(pid)}
        if len(workers) >= n:
            time.sleep(settle_s)  # let them import and start a sequence
            return workers
        time.sleep(0.2)
    _kill_group(proc)
    pytest.fail(f"generate did not start {n} workers")


def _cmdline(pid: int) -> bytes:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read()
    except OSError:
        return b""


@pytest.mark.slow
def test_workers_exit_when_their_parent_is_killed(tmp_path):
    proc = _start_generate(tmp_path, "--workers", "2", *BUSY_SETS)
    workers = _wait_for_workers(proc, 2)
    others = children(proc.pid) - workers  # the resource tracker
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(alive(p) for p in workers | others):
        time.sleep(0.2)
    survivors = [p for p in workers | others if alive(p)]
    _kill_group(proc)
    assert not survivors
    assert not list((tmp_path / "g").glob(".*.part"))  # a worker stopped mid-file removed its part


@pytest.mark.slow
@pytest.mark.parametrize("settle_s", [0.3, 3.0])  # while the workers import, and while they work
def test_ctrl_c_prints_one_line(tmp_path, settle_s):
    proc = _start_generate(tmp_path, "--workers", "2", *BUSY_SETS)
    workers = _wait_for_workers(proc, 2, settle_s)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal does: the whole group gets SIGINT
    try:
        proc.wait(timeout=60)
    finally:
        survivors = [p for p in workers if alive(p)]
        _kill_group(proc)
    assert proc.returncode == 130
    assert (tmp_path / "stderr").read_text() == "stella-bench: interrupted\n"
    assert not survivors
    assert not list((tmp_path / "g").glob(".*.part"))


GIB = 2**30


@pytest.mark.parametrize(
    ("setting", "parameter"),
    [("n_particles=1000000000", "n_particles"), ("duration_s=1e12", "duration_s")],
)
@pytest.mark.slow
def test_a_sequence_too_large_for_memory_is_refused_before_allocating(tmp_path, setting, parameter):
    # abc at 1e9 particles holds 20001 samples x 1e9 positions (3 float64) and track ids (int64):
    # 640 TB; 1e12 s at 10 kHz holds 1e16 samples. Neither can fit, so nothing may be allocated,
    # also under an 8 GiB address-space limit (`ulimit -v`), where the first array would fail.
    out = tmp_path / "g"
    proc = run_cli_with_memory_limit(8 * GIB, "generate", "abc-ci", "--out", str(out), "--set", setting)
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip()
    assert "\n" not in line and "Traceback" not in proc.stderr, proc.stderr
    assert parameter in line and "GiB" in line and "memory" in line, line
    assert not out.exists()
