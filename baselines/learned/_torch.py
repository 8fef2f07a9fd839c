"""Whether PyTorch (the ``ai`` extra) is installed, and the one-line message when it is not."""

from __future__ import annotations

import contextlib
import importlib.util
from collections.abc import Iterator

from stella_bench.errors import MissingExtraError

__all__ = ["INSTALL_AI", "MissingExtraError", "require", "torch_threads", "unavailable_reason"]

#: PyTorch's CPU build first: on Linux a plain `pip install torch` (which the extra would do) takes a
#: CUDA build of several GB. In a checkout, `make ai` does both.
INSTALL_AI = (
    "pip install torch --index-url https://download.pytorch.org/whl/cpu && pip install 'stella-bench[ai]'"
    " (in a checkout: make ai)"
)


def _missing(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is None
    except (ImportError, ValueError):  # a parent package that fails, or a module blocked in sys.modules
        return True


def unavailable_reason(*modules: str) -> str | None:
    """None when every module imports; else why not and what installs it (one line)."""
    missing = [m for m in modules if _missing(m)]
    if not missing:
        return None
    return f"needs {', '.join(missing)} (the 'ai' extra), not installed; install it with: {INSTALL_AI}"


def require(kind_name: str, *modules: str) -> None:
    """Raise `MissingExtraError` naming the plugin (``"detector 'heatmap'"``) when a module is missing."""
    reason = unavailable_reason(*modules)
    if reason:
        raise MissingExtraError(f"{kind_name} {reason}")


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run torch on ``n`` threads inside the block (results depend on the thread count in the last
    bits, so inference and training fix it), restoring the previous count after."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)
