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
