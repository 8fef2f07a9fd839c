import importlib.metadata
import sys
import textwrap

import pytest

from stella_bench.grid.registry import REGISTRIES, Registry, load_object


class Thing:
    """A thing for tests.

    More text.
    """


def test_register_get_names_and_description():
    reg = Registry("detector", "stella_bench.test-none")
    reg.register("b", Thing)
    reg.register("a", Thing)
    assert reg.names() == ["a", "b"] and "a" in reg and len(reg) == 2
    assert reg.get("a") is Thing
    assert next(reg.entries()).description == "A thing for tests."


def test_unknown_name_lists_the_valid_ones():
    reg = Registry("tracker", "stella_bench.test-none")
    reg.register("kalman", Thing)
    with pytest.raises(ValueError, match=r"unknown tracker 'spline'; valid: kalman \(or module:attr\)"):
        reg.get("spline")


def test_duplicate_and_bad_names_are_refused():
    reg = Registry("tracker", "stella_bench.test-none")
    reg.register("k", Thing)
    with pytest.raises(ValueError, match="tracker 'k' is already registered"):
        reg.register("k", Thing)
    with pytest.raises(ValueError, match="without ':'"):
        reg.register("a:b", Thing)


def test_module_colon_attr_loads_without_packaging(tmp_path, monkeypatch):
    (tmp_path / "my_algo.py").write_text(
        textwrap.dedent("""
        class Outer:
            class Inner:
                pass
    """)
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    reg = Registry("detector", "stella_bench.test-none")
    assert reg.get("my_algo:Outer.Inner").__name__ == "Inner"
    with pytest.raises(ValueError, match="has no attribute 'Missing'"):
        load_object("my_algo:Missing")
    with pytest.raises(ValueError, match="cannot import module 'no_such_module_xyz'"):
        load_object("no_such_module_xyz:A")
    with pytest.raises(ValueError, match="expected 'module:attr'"):
        load_object("my_algo:")
    sys.modules.pop("my_algo", None)


def test_entry_points_are_found_lazily_and_a_broken_one_is_reported(tmp_path, monkeypatch):
    (tmp_path / "plug_pkg.py").write_text("class Det:\n    description = 'from a plugin'\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    eps = importlib.metadata.EntryPoints(
        [
            importlib.metadata.EntryPoint("plug", "plug_pkg:Det", "stella_bench.test-group"),
            importlib.metadata.EntryPoint("broken", "plug_pkg:Nope", "stella_bench.test-group"),
        ]
    )
    monkeypatch.setattr("stella_bench.grid.registry.entry_points", lambda group: eps.select(group=group))
    reg = Registry("detector", "stella_bench.test-group")
    assert reg.names() == ["broken", "plug"]
    assert reg.get("plug").description == "from a plugin"
    with pytest.raises(ValueError, match=r"cannot load 'broken' \(entry point plug_pkg:Nope\)"):
        reg.get("broken")
    sys.modules.pop("plug_pkg", None)


def test_the_six_registries_exist():
    assert list(REGISTRIES) == ["presets", "detectors", "trackers", "filters", "pipelines", "metrics"]
    assert all(r.group == f"stella_bench.{name}" for name, r in REGISTRIES.items())


def test_module_attr_finds_a_module_in_the_current_directory(tmp_path, monkeypatch):
    # The console script's sys.path starts at its bin/ folder: `stella-bench run ... --detectors
    # myalgo.detect:Mine` in the folder holding myalgo/ failed with "cannot import module".
    package = tmp_path / "myalgo_beside"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "detect.py").write_text("class Mine:\n    name = 'mine'\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", ".", str(tmp_path))])
    assert load_object("myalgo_beside.detect:Mine").name == "mine"
    assert str(tmp_path) in sys.path  # kept, so that spawned workers find it too
    with pytest.raises(ValueError, match=r"looked on sys\.path and in the current directory"):
        load_object("not_beside_either:Mine")
    for name in ("myalgo_beside.detect", "myalgo_beside"):
        sys.modules.pop(name, None)
