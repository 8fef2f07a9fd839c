"""Search spaces declared with a plugin's parameters: the range `stella-bench tune` may try.

A ``Params`` field made with ``param(default, unit, description, search=Range(...))`` carries its
range; a field without one is held fixed at its value. The ranges are data (a `Range` per field),
so `stella-bench list` prints them, a third-party plugin declares its own the same way, and a
``--space`` file (JSON or TOML) replaces or removes them without code.

Examples
--------
>>> Range(1e-8, 1e-2, log=True).text("float")
'log 1e-08..0.01'
>>> Range(2, 10).text("int")
'int 2..10'
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, get_type_hints

__all__ = ["Range", "declared_space", "field_types", "load_space_file", "space_of"]


@dataclass(frozen=True)
class Range:
    """Where a parameter may be searched.

    Parameters
    ----------
    low, high : float or int
        Bounds, both included, in the parameter's own unit (``low < high``).
    log : bool
        Sample uniformly in log(value) (``low > 0``): for noise densities over decades.
    step : float or int, optional
        Grid spacing (an int parameter steps by 1 unless given).
    choices : tuple, optional
        The values to try instead of a numeric range (a bool or a str parameter).
    """

    low: float | int | None = None
    high: float | int | None = None
    log: bool = False
    step: float | int | None = None
    choices: tuple | None = None

    def check(self, where: str, type_name: str) -> None:
        """Refuse a range that cannot be searched, in one line naming ``where``.

        ``type_name`` is the field's type ('float', 'int', 'bool', 'str')."""
        if self.choices is not None:
            if self.low is not None or self.high is not None or self.log or self.step is not None:
                raise ValueError(f"{where}: a range has either choices or low/high, not both")
            if len(self.choices) == 0:
                raise ValueError(f"{where}: choices must not be empty")
            return
        if type_name not in ("float", "int"):
            raise ValueError(f"{where}: a {type_name} parameter needs choices, not low/high")
        for name, value in (("low", self.low), ("high", self.high)):
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"{where}: {name} must be a finite number; got {value!r}")
            if type_name == "int" and value != int(value):
                raise ValueError(f"{where}: {name} of an integer parameter must be an integer; got {value!r}")
        if not self.low < self.high:
            raise ValueError(f"{where}: low must be below high; got {self.low!r}..{self.high!r}")
        if self.log and self.low <= 0:
            raise ValueError(f"{where}: a log range needs low > 0; got {self.low!r}")
        if self.step is not None:
            if isinstance(self.step, bool) or not isinstance(self.step, int | float) or not self.step > 0:
                raise ValueError(f"{where}: step must be > 0; got {self.step!r}")
            if self.log:
                raise ValueError(f"{where}: a log range cannot have a step")

    def text(self, type_name: str) -> str:
        """The range as `stella-bench list` prints it: 'log 1e-08..0.01', 'int 2..10', '{true, false}'."""
        if self.choices is not None:
            return "{" + ", ".join(json.dumps(c) for c in self.choices) + "}"
        scale = "log " if self.log else ("int " if type_name == "int" else "")
        step = f" step {self.step:g}" if self.step is not None else ""
        return f"{scale}{self.low:g}..{self.high:g}{step}"

    def to_dict(self) -> dict[str, Any]:
        """The range as a ``--space`` file writes it (only the keys that are set)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v not in (None, False)}


def field_types(params_cls: type) -> dict[str, str]:
    """Each field's type name ('float', 'int', 'bool', 'str') of a ``Params`` dataclass."""
    hints = get_type_hints(params_cls)
    return {
        f.name: getattr(hints[f.name], "__name__", str(hints[f.name])) for f in dataclasses.fields(params_cls)
    }


def declared_space(params_cls: type) -> dict[str, Range]:
    """The ranges a ``Params`` dataclass declares (``param(..., search=Range(...))``), by field.

    Raises
    ------
    ValueError
        When a declared range cannot be searched (naming the class and the field).
    """
    if not (dataclasses.is_dataclass(params_cls) and isinstance(params_cls, type)):
        return {}
    types = field_types(params_cls)
    space = {}
    for f in dataclasses.fields(params_cls):
        found = f.metadata.get("search")
        if found is None:
            continue
        if not isinstance(found, Range):
            raise ValueError(f"{params_cls.__name__}.{f.name}: search must be a Range; got {found!r}")
        found.check(f"{params_cls.__name__}.{f.name}", types[f.name])
        space[f.name] = found
    return space


def _range_from_data(where: str, data: Any) -> Range | None:
    """A ``--space`` entry: null (hold fixed), a list of choices, or a table low/high/log/step."""
    if data is None or data == "fixed":
        return None
    if isinstance(data, list):
        return Range(choices=tuple(data))
    if not isinstance(data, dict):
        raise ValueError(
            f"{where}: expected a table with low and high, a list of choices, or null; got {data!r}"
        )
    unknown = sorted(set(data) - {"low", "high", "log", "step", "choices"})
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; valid: low, high, log, step, choices")
    if "choices" in data:
        if not isinstance(data["choices"], list):
            raise ValueError(f"{where}: choices must be a list; got {data['choices']!r}")
        return Range(choices=tuple(data["choices"]), **{k: v for k, v in data.items() if k != "choices"})
    if not isinstance(data.get("log", False), bool):
        raise ValueError(f"{where}: log must be true or false; got {data['log']!r}")
    return Range(data.get("low"), data.get("high"), log=data.get("log", False), step=data.get("step"))


def load_space_file(path: str | os.PathLike) -> dict[str, dict[str, Range | None]]:
    """A ``--space`` file's ranges, by stage ('detector', 'tracker', 'filter.NAME') and parameter.

    The file (JSON, or TOML by its ``.toml`` suffix) holds a table per kind, the filters' by name::

        {"detector": {"eps_px": {"low": 2, "high": 8}, "min_samples": null},
         "tracker": {"q_velocity": {"low": 1, "high": 1e6, "log": true}, "beta": [0.4, 0.8, 1.2]},
         "filter": {"uod": {"threshold": {"low": 1.5, "high": 4}}}}

    A table gives low/high (and log, step), a list gives choices, null holds the parameter fixed.
    Whether each parameter exists is checked against the plugin later (`space_of`).

    Raises
    ------
    ValueError
        One line naming the file and the problem.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--space {path}: no such file")
    try:
        text = path.read_text()
        data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(
            f"--space {path}: not valid {'TOML' if path.suffix == '.toml' else 'JSON'} ({exc})"
        ) from None
    kinds = {"detector", "tracker", "filter"}
    if not isinstance(data, dict) or set(data) - kinds:
        extra = sorted(set(data) - kinds) if isinstance(data, dict) else data
        raise ValueError(
            f"--space {path}: expected tables 'detector', 'tracker' and/or 'filter'; got {extra!r}"
        )
    tables = {k: v for k, v in data.items() if k != "filter"}
    filters = data.get("filter", {})
    if not isinstance(filters, dict):
        raise ValueError(f"--space {path}: filter must be a table of filters by name; got {filters!r}")
    tables.update({f"filter.{name}": table for name, table in filters.items()})
    out: dict[str, dict[str, Range | None]] = {}
    for stage, table in tables.items():
        if not isinstance(table, dict):
            raise ValueError(f"--space {path}: {stage} must be a table of parameters; got {table!r}")
        out[stage] = {
            name: _range_from_data(f"--space {path}: {stage}.{name}", v) for name, v in table.items()
        }
    return out


def space_of(
    kind: str,
    name: str,
    params_cls: type | None,
    overrides: dict[str, Range | None] | None = None,
    fixed: tuple[str, ...] | list[str] = (),
) -> dict[str, Range]:
    """The ranges tuned for one plugin: those it declares, replaced (or removed, None) by
    ``overrides`` from a ``--space`` file, less the ``fixed`` parameters (given with ``--set``).

    Raises
    ------
    ValueError
        For an override of a parameter the plugin does not have, or a range that cannot be
        searched for the parameter's type (naming the plugin and the parameter).
    """
    space = declared_space(params_cls) if params_cls is not None else {}
    types = field_types(params_cls) if params_cls is not None else {}
    for param, found in (overrides or {}).items():
        if param not in types:
            valid = ", ".join(types) or "none"
            raise ValueError(f"--space: {kind} {name!r} has no parameter {param!r}; valid: {valid}")
        if found is None:
            space.pop(param, None)
            continue
        found.check(f"--space: {kind}.{param}", types[param])
        space[param] = found
    for param in fixed:
        space.pop(param, None)
    return space
