"""Helpers for the fault tests: a command line run in a child process under a file-size limit (the
portable stand-in for a full disk) or an address-space limit, a folder this process may not
write, the processes of a tree."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

# Runs the CLI under one resource limit (argv: the limit's name, its value, the command line).
# RLIMIT_FSIZE: any write past the limit fails with EFBIG, as a full disk fails with ENOSPC
# (SIGXFSZ ignored so the write returns the error instead of killing the process). RLIMIT_AS: the
# process's whole address space, what `ulimit -v` sets.
_LIMITED = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
kind, limit = getattr(resource, sys.argv[1]), int(sys.argv[2])
resource.setrlimit(kind, (limit, limit))
from stella_bench.cli import main
sys.exit(main(sys.argv[3:]))
"""


def _run_cli_with_limit(kind: str, limit: int, argv: tuple[str, ...], timeout_s: float):
    return subprocess.run(
        [sys.executable, "-c", _LIMITED, kind, str(limit), *argv],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )


def run_cli_with_file_limit(limit_bytes: int, *argv: str, timeout_s: float = 240):
    """``stella-bench ARGV`` in a child process that cannot write files beyond ``limit_bytes``."""
    return _run_cli_with_limit("RLIMIT_FSIZE", limit_bytes, argv, timeout_s)


def run_cli_with_memory_limit(limit_bytes: int, *argv: str, timeout_s: float = 240):
    """``stella-bench ARGV`` in a child process whose address space may not exceed ``limit_bytes``."""
    return _run_cli_with_limit("RLIMIT_AS", limit_bytes, argv, timeout_s)


def unwritable_folder(tmp_path: Path) -> Path:
    """A path whose creation fails with PermissionError: under a read-only folder, or (root ignores
    permission bits) under /sys, which refuses new entries even to root."""
    if os.geteuid() == 0:
        return Path("/sys/stella-bench-test-out")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    return locked / "out"


def children(pid: int) -> set[int]:
    """The pids whose parent is ``pid`` (Linux /proc)."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.add(int(stat.parent.name))
    return found


def alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie counts as gone)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"
