"""A detector, tracker, filter or pipeline as the runner sees it: name, parameter overrides,
resolved parameters and identity (what a result's path is derived from).

A registered name or a ``module:Class`` string is resolved once, in the process that plans the
grid, so that a bad name, a class without ``run`` or a bad parameter fails before any work starts.
The workers rebuild the instance from the same name and overrides.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stella_bench.grid.plugins import INPUTS
from stella_bench.grid.registry import PLUGIN_REGISTRIES

__all__ = ["PluginSpec", "base_name", "parse_plugin_sets", "parse_value", "resolve_plugin", "tuning_text"]


def parse_value(text: str) -> Any:
    """A ``--set`` value: JSON where it parses (numbers, true/false, null, quoted strings), else the
    text itself."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_plugin_sets(items: list[str] | None) -> dict[tuple[str, str], dict[str, Any]]:
    """``detector.NAME.param=value`` / ``tracker.NAME.param=value`` / ``filter.NAME.param=value`` /
    ``pipeline.NAME.param=value`` options, by (kind, name).

    NAME may itself contain dots or a ``module:Class``; the parameter is the text after the last
    dot before ``=``."""
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        kind, _, rest = key.partition(".")
        name, dot, param = rest.rpartition(".")
        if not sep or kind not in PLUGIN_REGISTRIES or not dot or not name or not param:
            raise ValueError(
                f"--set {item!r}: expected detector.NAME.param=value, tracker.NAME.param=value, "
                "filter.NAME.param=value or pipeline.NAME.param=value"
            )
        out.setdefault((kind, name), {})[param] = parse_value(value)
    return out


def tuning_text(tuning: dict[str, Any] | None) -> str:
    """A spec's tuning origin as one phrase: 'tuned (val, 40 trials)', or '' for defaults."""
    if not tuning:
        return ""
    n = tuning.get("n_trials")
    trials = f", {n} trial{'s' * (n != 1)}" if isinstance(n, int) else ""
    return f"tuned ({tuning.get('split', '?')}{trials})"


def base_name(label: str) -> str:
    """The plugin name of a label: ``dbscan[eps_px=5.0]`` -> ``dbscan``."""
    return str(label).split("[", 1)[0]


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)


def _source_sha256(obj: Any) -> str | None:
    """sha256 of the file defining a plugin from outside stella-bench, so that editing it makes
    new results rather than reusing stale ones (stella-bench's own are covered by its version)."""
    module = getattr(obj, "__module__", "") or ""
    if module.split(".")[0] == "stella_bench":
        return None
    try:
        path = inspect.getsourcefile(obj)
    except TypeError:
        return None
    if not path or not Path(path).is_file():
        return None
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclass(frozen=True)
class PluginSpec:
    """A configured detector, tracker, filter or pipeline.

    Attributes
    ----------
    kind : str
        'detector', 'tracker', 'filter' or 'pipeline'.
    name : str
        The registered name, or ``module:Class``.
    overrides : dict
        Parameters given by the user (``--set``), passed to the class as keyword arguments.
    params : dict
        Every parameter's effective value (defaults included), for the result's identity.
    source_sha256 : str or None
        For plugins outside stella-bench, the sha256 of their source file.
    fingerprint : str or None
        What the instance's ``fingerprint()`` says identifies it beyond its parameters (a learned
        detector: the sha256 of its weights), so that new weights make new results.
    inputs : tuple of str
        A pipeline's declared inputs (`stella_bench.grid.plugins.INPUTS`); empty for the others.
    tuning : dict or None
        Where the parameters came from when a tuned configuration (`stella-bench tune`'s params
        file) set them: the split and trial count it was tuned on, the study, and ``params``, the
        names it set. Part of the identity, and the label reads ``name[tuned]``.
    settings : dict or None
        The data set's recommended values under the others (`stella_bench.grid.settings`):
        ``origin`` (the preset) and ``params``. Part of the identity; not shown in the label.
    """

    kind: str
    name: str
    overrides: dict[str, Any] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    source_sha256: str | None = None
    fingerprint: str | None = None
    inputs: tuple[str, ...] = ()
    tuning: dict[str, Any] | None = None
    settings: dict[str, Any] | None = None

    @property
    def label(self) -> str:
        """The name, with the overridden parameters in brackets: ``dbscan[eps_px=5.0]``; a tuned
        configuration's as ``dbscan[tuned]`` (its values are in the params file and the cell), a Pareto
        front member's with its trial, ``dbscan[tuned#12]``, and any parameter set beyond it:
        ``dbscan[tuned,eps_px=5.0]``."""
        from_file = set(self.tuning.get("params", ())) if self.tuning else set()
        from_file |= set(self.settings.get("params", ())) if self.settings else set()
        shown = [
            f"{k}={self.params.get(k, v)}" for k, v in sorted(self.overrides.items()) if k not in from_file
        ]
        if self.tuning:
            member = self.tuning.get("pareto_trial")
            shown.insert(0, "tuned" if member is None else f"tuned#{member}")
        return f"{self.name}[{','.join(shown)}]" if shown else self.name

    def identity(self) -> dict[str, Any]:
        ident = {"name": self.name, "params": self.params, "source_sha256": self.source_sha256}
        if self.fingerprint is not None:  # only where there is one: other results keep their paths
            ident["fingerprint"] = self.fingerprint
        if self.tuning is not None:  # a tuned row is its own result, even where its values match a --set
            ident["tuning"] = self.tuning
        if self.settings is not None:
            ident["settings"] = self.settings
        return ident

    def instantiate(self) -> Any:
        """A fresh instance (in the worker that runs it)."""
        return PLUGIN_REGISTRIES[self.kind].get(self.name)(**self.overrides)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def resolve_plugin(
    kind: str,
    name: str,
    overrides: dict[str, Any] | None = None,
    *,
    tuning: dict[str, Any] | None = None,
    settings: dict[str, Any] | None = None,
) -> PluginSpec:
    """Load ``name`` (registered, or ``module:Class``), build it once with ``overrides`` and record
    its effective parameters (and ``tuning`` and ``settings``, the origins of tuned values and of
    the data set's: `PluginSpec.tuning`, `PluginSpec.settings`).

    Raises
    ------
    ValueError
        One line: an unknown name (listing the registered ones), a module that does not import,
        an object without a ``run`` method, or a parameter the class refuses.
    """
    registry = PLUGIN_REGISTRIES[kind]
    overrides = dict(overrides or {})
    obj = registry.get(name)
    if not inspect.isclass(obj):
        raise ValueError(f"{kind} {name!r} must be a class with a run method; got {type(obj).__name__}")
    if not callable(getattr(obj, "run", None)):
        raise ValueError(f"{kind} {name!r} has no run method; a {kind} is a class with run()")
    try:
        instance = obj(**overrides)
    except ValueError:
        raise
    except TypeError as exc:  # a class that is not a stella_bench plugin refusing a keyword
        raise ValueError(
            f"{kind} {name!r} does not accept the parameters {sorted(overrides)}: {exc}"
        ) from None
    params = getattr(instance, "params", None)
    if dataclasses.is_dataclass(params) and not isinstance(params, type):
        resolved = dataclasses.asdict(params)
    elif isinstance(params, dict):
        resolved = dict(params)
    else:
        resolved = dict(overrides)
    fingerprint = getattr(instance, "fingerprint", None)
    inputs = tuple(getattr(instance, "inputs", ("events",))) if kind == "pipeline" else ()
    unknown = [i for i in inputs if i not in INPUTS]
    if unknown:
        raise ValueError(f"pipeline {name!r} declares unknown inputs {unknown}; valid: {', '.join(INPUTS)}")
    return PluginSpec(
        kind,
        name,
        _jsonable(overrides),
        _jsonable(resolved),
        _source_sha256(obj),
        fingerprint() if callable(fingerprint) else None,
        inputs,
        _jsonable(tuning) if tuning is not None else None,
        _jsonable(settings) if settings is not None else None,
    )
