"""Another git revision of this project, runnable beside the working tree: for the benchmarks that
time a change against the code before it in the same run (`bench_generate.py`, `bench_grid.py`)."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import sysconfig
from collections.abc import Iterator
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def revision_python(rev: str, workdir: Path) -> Iterator[str]:
    """A Python whose ``stella_bench`` is revision ``rev``: a git worktree plus a throw-away virtual
    environment that reuses this environment's packages (a .pth line) and installs only the
    project. The worktree is removed on exit."""
    tree, venv = workdir / "tree", workdir / "venv"
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(tree), rev], check=True)
    try:
        subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
        site = Path(sysconfig.get_paths(vars={"base": str(venv), "platbase": str(venv)})["purelib"])
        (site / "shared.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
        python = str(venv / "bin" / "python")
        subprocess.run(
            [python, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "-e", str(tree)],
            check=True,
        )
        yield python
    finally:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)])


def own_numba_cache(workdir: Path, side: str) -> dict[str, str]:
    """The environment for one side of a comparison: this environment with a numba cache folder
    of the side's own, empty until its unmeasured warm-up run compiles into it.

    numba drops a cached function when its own file changes, not when a compiled function it calls
    from another file does, so a working tree's ``__pycache__`` can hold an edited function's old
    machine code inside its callers: on 2026-12-20 ``dbscan.window_dbscan`` still ran the old
    ``pixel_grid._dbscan`` (0.45 s more on a full abc sequence) until the caches were cleared."""
    return {**os.environ, "NUMBA_CACHE_DIR": str(workdir / f"numba-{side}")}
