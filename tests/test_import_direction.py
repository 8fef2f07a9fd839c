"""DESIGN.md section 1: metrics never import baselines, baselines never import generators, and the
core imports neither at module level (only the CLI, inside its command handlers)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "metrics": ("stella_bench.baselines",),
    "baselines": ("stella_bench.generators",),
    "generators": ("stella_bench.metrics", "stella_bench.baselines"),
    "stella_bench": ("stella_bench.metrics", "stella_bench.baselines", "stella_bench.generators"),
}


def module_level_imports(path: Path) -> set[str]:
    names = set()
    for node in ast.parse(path.read_text()).body:  # module level only: lazy imports in functions are allowed
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


@pytest.mark.parametrize("folder", sorted(FORBIDDEN))
def test_import_direction(folder):
    for path in (ROOT / folder).rglob("*.py"):
        for name in module_level_imports(path):
            assert not name.startswith(FORBIDDEN[folder]), f"{path.relative_to(ROOT)} imports {name}"


def all_imports(path: Path) -> set[str]:
    """Every module a file imports, at module level or inside functions."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


OPTIONAL_AI = ("torch", "onnxruntime", "onnx")


def test_only_the_learned_detectors_import_torch():
    """The 'ai' extra is optional: nothing outside baselines/learned/ may import torch, and inside it
    only the network definitions import it at module level (the detector classes load without it)."""
    learned = ROOT / "baselines" / "learned"
    for folder in ("stella_bench", "generators", "metrics", "baselines"):
        for path in (ROOT / folder).rglob("*.py"):
            if learned in path.parents:
                continue
            hits = {n for n in all_imports(path) if n.split(".")[0] in OPTIONAL_AI}
            assert not hits, f"{path.relative_to(ROOT)} imports {hits}"
    for path in learned.glob("*.py"):
        hits = {n for n in module_level_imports(path) if n.split(".")[0] in OPTIONAL_AI}
        assert not hits or path.name == "networks.py", (
            f"{path.relative_to(ROOT)} imports {hits} at module level"
        )
