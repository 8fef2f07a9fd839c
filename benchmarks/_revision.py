"""Another git revision of this project, runnable beside the working tree: for the benchmarks that
time a change against the code before it in the same run (`bench_generate.py`, `bench_grid.py`)."""

from __future__ import annotations

import contextlib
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
