"""Registries of named components: presets, detectors, trackers, pipelines and metrics.

Each registry is an explicit table name -> object with a one-line description. Built-ins and
third-party packages alike register through entry points (group ``stella_bench.<kind>``), loaded
lazily on first use; a ``module:attr`` string loads an object without any packaging.

Metrics and presets come in suites: such an entry point names a mapping name -> component, and
each item is registered under its own name (one entry point per metric would repeat the table in
pyproject.toml).
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

__all__ = [
    "DETECTORS",
    "FILTERS",
    "METRICS",
    "PIPELINES",
    "PLUGIN_REGISTRIES",
    "PRESETS",
    "REGISTRIES",
    "TRACKERS",
    "Registry",
    "RegistryEntry",
    "load_object",
]


def _import(module_name: str) -> Any:
    """Import a module as ``python -m`` would: from ``sys.path``, then from the current directory.

    The console script's ``sys.path`` starts at its own ``bin/`` folder, not at the directory it
    runs in, so ``myalgo.detect:MyDetector`` beside the user would not be found. The directory is
    appended (installed packages win), and stays, so that spawned workers find the module too.
    """
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        top = module_name.split(".")[0]
        here = os.getcwd()
        beside = (Path(here) / f"{top}.py").is_file() or (Path(here) / top).is_dir()
        if exc.name != top or not beside or here in sys.path:
            raise
        sys.path.append(here)
        importlib.invalidate_caches()
        return importlib.import_module(module_name)


def load_object(spec: str) -> Any:
    """Import ``module:attr`` (``attr`` may be dotted) and return the object.

    The module is looked up on ``sys.path`` (installed packages, ``PYTHONPATH``) and then in the
    current directory.

    Raises
    ------
    ValueError
        When ``spec`` is not of that form, or the module or attribute cannot be imported.
    """
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise ValueError(f"expected 'module:attr'; got {spec!r}")
    try:
        obj: Any = _import(module_name)
    except ImportError as exc:
        raise ValueError(
            f"cannot import module {module_name!r} for {spec!r}: {exc} (looked on sys.path and in "
            "the current directory; install its package or add its folder to PYTHONPATH)"
        ) from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f"module {module_name!r} has no attribute {attr!r}") from None
    return obj


def _constant(obj: Any) -> Callable[[], Any]:
    return lambda: obj


def _raiser(exc: Exception) -> Callable[[], Any]:
    def load() -> Any:
        raise exc

    return load


@dataclass
class RegistryEntry:
    """One registered component. ``loader`` defers an entry point's import until it is needed."""

    name: str
    loader: Callable[[], Any]
    source: str
    _obj: Any = field(default=None, repr=False)
    _loaded: bool = field(default=False, repr=False)

    def load(self) -> Any:
        """The component itself; raises ``ValueError`` when its entry point cannot be imported."""
        if not self._loaded:
            try:
                self._obj = self.loader()
            except Exception as exc:  # a broken third-party plugin must not take the others down
                raise ValueError(f"cannot load {self.name!r} ({self.source}): {exc}") from exc
            self._loaded = True
        return self._obj

    @property
    def description(self) -> str:
        obj = self.load()
        explicit = getattr(obj, "description", None)
        if isinstance(explicit, str) and explicit:
            return explicit
        doc = (getattr(obj, "__doc__", None) or "").strip()
        return doc.splitlines()[0] if doc else ""


class Registry:
    """Name -> component table for one kind of plugin.

    Parameters
    ----------
    kind : str
        Singular noun used in messages ("detector").
    group : str
        Entry-point group scanned on first use ("stella_bench.detectors").
    suites : bool, default False
        Each entry point names a mapping of several components, registered one by one.
    scheme_group : str, optional
        Entry-point group of name schemes: an entry ``torchscript`` there makes
        ``torchscript:PATH`` mean ``<that class>.bound(PATH)`` (a component configured by a file)
        rather than ``module:attr``.
    """

    def __init__(
        self, kind: str, group: str, *, suites: bool = False, scheme_group: str | None = None
    ) -> None:
        self.kind = kind
        self.group = group
        self.suites = suites
        self.scheme_group = scheme_group
        self._entries: dict[str, RegistryEntry] = {}
        self._schemes: dict[str, RegistryEntry] | None = None
        self._scanned = False

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {self.group!r})"

    def _scan(self) -> None:
        if self._scanned:
            return
        self._scanned = True
        for ep in sorted(entry_points(group=self.group), key=lambda ep: ep.name):
            if self.suites:
                self._scan_suite(ep)
            elif ep.name not in self._entries:  # an explicit registration wins over a packaged one
                self._entries[ep.name] = RegistryEntry(ep.name, ep.load, f"entry point {ep.value}")

    def _scan_suite(self, ep) -> None:
        source = f"entry point {ep.value}"
        try:
            suite = ep.load()
            if not isinstance(suite, Mapping):
                raise TypeError(f"a {self.kind} suite must be a mapping; got {type(suite).__name__}")
        except Exception as exc:  # a broken suite shows up under its own name; the rest still load
            self._entries.setdefault(ep.name, RegistryEntry(ep.name, _raiser(exc), source))
            return
        for name, obj in suite.items():
            self._entries.setdefault(name, RegistryEntry(name, _constant(obj), source))

    def register(self, name: str, obj: Any) -> Any:
        """Register ``obj`` under ``name`` and return it (so it also works as a decorator helper)."""
        if not isinstance(name, str) or not name or ":" in name:
            raise ValueError(f"{self.kind} name must be a non-empty string without ':'; got {name!r}")
        self._scan()
        if name in self._entries:
            raise ValueError(f"{self.kind} {name!r} is already registered ({self._entries[name].source})")
        self._entries[name] = RegistryEntry(name, _constant(obj), "registered in code")
        return obj

    def names(self) -> list[str]:
        """Registered names, sorted."""
        self._scan()
        return sorted(self._entries)

    def entries(self) -> Iterator[RegistryEntry]:
        """The entries in registration order (entry points by name, a suite in its own order)."""
        self._scan()
        return iter(list(self._entries.values()))

    def __contains__(self, name: object) -> bool:
        self._scan()
        return name in self._entries

    def __len__(self) -> int:
        self._scan()
        return len(self._entries)

    def schemes(self) -> dict[str, RegistryEntry]:
        """The name schemes (``torchscript``, ``onnx``), by prefix."""
        if self._schemes is None:
            self._schemes = {}
            if self.scheme_group:
                for ep in sorted(entry_points(group=self.scheme_group), key=lambda ep: ep.name):
                    self._schemes[ep.name] = RegistryEntry(ep.name, ep.load, f"entry point {ep.value}")
        return self._schemes

    def unavailable(self, name: str) -> str | None:
        """Why the component cannot run on this machine (its ``unavailable_reason()``, such as a
        missing optional dependency), or None."""
        reason = getattr(self.get(name), "unavailable_reason", None)
        return reason() if callable(reason) else None

    def get(self, name: str) -> Any:
        """The component registered as ``name``, a scheme's component (``torchscript:PATH``), or the
        object named by a ``module:attr`` string.

        Raises
        ------
        ValueError
            For an unknown name (listing the registered ones) or an import that fails.
        """
        if ":" in name:
            prefix, _, rest = name.partition(":")
            if prefix in self.schemes():
                return self.schemes()[prefix].load().bound(rest)
            return load_object(name)
        self._scan()
        if name not in self._entries:
            valid = ", ".join(self.names()) or "none registered"
            raise ValueError(f"unknown {self.kind} {name!r}; valid: {valid} (or module:attr)")
        return self._entries[name].load()


PRESETS = Registry("preset", "stella_bench.presets", suites=True)
DETECTORS = Registry("detector", "stella_bench.detectors", scheme_group="stella_bench.detector_schemes")
TRACKERS = Registry("tracker", "stella_bench.trackers")
#: Validation steps after a chain's tracker (`plugins.Filter`).
FILTERS = Registry("filter", "stella_bench.filters")
#: Sequence-to-tracks methods that are not a detector + tracker pair (`plugins.Pipeline`).
PIPELINES = Registry("pipeline", "stella_bench.pipelines")
METRICS = Registry("metric", "stella_bench.metrics", suites=True)

#: The registries of the grid's plugins by their kind (a `PluginSpec`'s ``kind``).
PLUGIN_REGISTRIES: dict[str, Registry] = {
    "detector": DETECTORS,
    "tracker": TRACKERS,
    "filter": FILTERS,
    "pipeline": PIPELINES,
}

#: Every registry by its plural name, in the order `stella-bench list` prints them.
REGISTRIES: dict[str, Registry] = {
    "presets": PRESETS,
    "detectors": DETECTORS,
    "trackers": TRACKERS,
    "filters": FILTERS,
    "pipelines": PIPELINES,
    "metrics": METRICS,
}
