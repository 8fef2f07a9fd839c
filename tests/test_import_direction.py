"""docs/development.md ("What is here"): metrics never import baselines, baselines never import
generators, and the core imports neither at module level (only the CLI, inside its command
handlers). Inside the core, each folder imports only the floors below it (root, data, formats,
grid, reports, cli), and no module imports itself round a circle."""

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


# The core's floors, from the ground up: each folder imports only itself and the floors below it.
CORE_FLOORS = ("root", "data", "formats", "grid", "reports", "tuning", "cli")
PLUGIN_PACKAGES = ("generators", "metrics", "baselines")  # above the core; imported lazily (test above)


def core_floor(module: str) -> str | None:
    """The floor of a core module name (``stella_bench.grid.tasks`` -> 'grid'); None outside the core."""
    parts = module.split(".")
    if parts[0] != "stella_bench" or (len(parts) > 1 and parts[1] in PLUGIN_PACKAGES):
        return None
    if len(parts) > 1 and parts[1] in CORE_FLOORS:
        return parts[1]
    return "root"


def core_modules() -> dict[str, Path]:
    modules = {}
    for path in (ROOT / "stella_bench").rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        modules[".".join(parts)] = path
    return modules


def test_each_core_folder_imports_only_the_floors_below_it():
    rank = {floor: i for i, floor in enumerate(CORE_FLOORS)}
    # The public names (the package's, the plugin author's, the conformance kit's) gather what
    # lies on every floor; `python -m` runs the CLI.
    exempt = {"stella_bench", "stella_bench.plugins", "stella_bench.testing", "stella_bench.__main__"}
    for module, path in core_modules().items():
        if module in exempt:
            continue
        own = core_floor(module)
        for name in all_imports(path):
            floor = core_floor(name)
            assert floor is None or rank[floor] <= rank[own], (
                f"{path.relative_to(ROOT)} ({own}) imports {name} ({floor}), a floor above it"
            )


def imported_modules(path: Path, modules: dict[str, Path]) -> set[str]:
    """The core modules a file imports; ``from package import submodule`` names the submodule."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            subs = {f"{node.module}.{alias.name}" for alias in node.names} & set(modules)
            names.update(subs or {node.module})
    return names & set(modules)


def test_the_core_has_no_import_circle():
    modules = core_modules()
    graph = {m: imported_modules(p, modules) - {m, "stella_bench"} for m, p in modules.items()}
    state: dict[str, int] = {}  # 1 on the current path, 2 done

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                pytest.fail("import circle: " + " -> ".join([*path[path.index(nxt) :], nxt]))
            if nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])


# The generator's framework and the modules that implement its stages (registered by entry point).
GENERATOR_FRAMEWORK = ("stages", "params", "sequence_gen", "dataset_gen")
GENERATOR_STAGES = ("scene", "disc", "routes", "dvs", "readout", "camera")


def generator_modules_imported(path: Path) -> set[str]:
    """The generators' own modules a file imports (relatively or by full name), by file name."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            names.add((node.module or "").split(".")[0])
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("stella_bench.generators."):
            names.add(node.module.split(".")[2])
    return names


def test_the_generator_reaches_its_stages_only_through_their_registries():
    """A new scene, route, sensor or readout is a module and an entry point: nothing in the
    framework that chains the stages names a built-in one."""
    for name in GENERATOR_FRAMEWORK:
        path = ROOT / "generators" / f"{name}.py"
        hits = generator_modules_imported(path) & set(GENERATOR_STAGES)
        assert not hits, f"{path.relative_to(ROOT)} imports the stage modules {sorted(hits)}"


def test_no_core_module_imports_the_public_facades():
    """`stella_bench.plugins` and `stella_bench.testing` are for code outside the core; a core module
    importing them would stand on a floor above its own."""
    facades = ("stella_bench.plugins", "stella_bench.testing")
    for module, path in core_modules().items():
        if module in facades:
            continue
        hits = {n for n in all_imports(path) if n in facades}
        assert not hits, f"{path.relative_to(ROOT)} imports {hits}"
