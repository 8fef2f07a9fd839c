"""Recommended baseline settings per data set: parameters a preset says its sequences need.

The baselines' defaults are STELLA's, made for abc (|U^| = 600 px/s, 2 ms windows). A preset whose
physics differs (the rotating disc: 4-80 px/ms) may carry settings for the detectors and trackers,
and `run`, `score`, `tune` and the leaderboard use them on its data sets. Precedence, lowest
first: a plugin's default, the data set's setting, a tuned value (``--params``), ``--set``.

A preset's table (``Preset.settings``)::

    {"detector": {"*": {"dt_s": {"rule": "displacement", "px": 4.0}}},
     "tracker": {"*": {"dt_s": {"rule": "displacement", "px": 4.0},
                       "q_acceleration": {"rule": "circular_jerk", "c": 0.7, "rate_param": "disc_rate_hz"}},
                 "kalman-rts": {...}}}

``"*"`` applies to every plugin of the kind that has the parameter (third-party ones too); a
named plugin's entry wins over it. A value is a number, bool or string, or a rule evaluated per
sequence from its attributes and generator parameters (`RULES`): a disc preset sweeps rotation
rates 20-fold, so one window length cannot serve all of its sequences.

The values a cell ran with, and their origin, are in its ``cell.json`` (the specs' ``settings``);
the plugin's label stays its name, so a data set's rows read as the plugins they are.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .plugin_spec import PluginSpec, resolve_plugin

__all__ = [
    "RULES",
    "Rule",
    "check_settings",
    "describe_settings",
    "preset_settings",
    "sequence_values",
    "settings_text",
    "with_settings",
]

KINDS = ("detector", "tracker")


def _peak_speed(attrs: dict[str, Any]) -> float:
    speed = float(attrs.get("peak_velocity_px_s") or math.nan)
    if not speed > 0:
        raise ValueError(
            f"needs the sequence attribute peak_velocity_px_s > 0; got {attrs.get('peak_velocity_px_s')!r}"
        )
    return speed


def _displacement(attrs: dict[str, Any], params: dict[str, Any], *, px: float) -> float:
    return px / _peak_speed(attrs)


def _circular_jerk(attrs: dict[str, Any], params: dict[str, Any], *, c: float, rate_param: str) -> float:
    rate = params.get(rate_param)
    if not isinstance(rate, int | float) or not rate > 0:
        raise ValueError(f"needs the generator parameter {rate_param} > 0; got {rate!r}")
    omega = 2 * math.pi * float(rate)
    return c * omega**3 * _peak_speed(attrs) ** 2


@dataclass(frozen=True)
class Rule:
    """A setting derived from a sequence's physics.

    Attributes
    ----------
    args : tuple of str
        The arguments the rule's table entry must give.
    text : str
        The formula, for ``info`` and the leaderboard.
    evaluate : callable
        ``(attrs, params, **args) -> value``.
    """

    args: tuple[str, ...]
    text: str
    evaluate: Callable[..., float]


RULES: dict[str, Rule] = {
    # A window in which a particle at the peak speed moves `px` pixels. A spot's events per window
    # scale with the distance it moves in it, not with the window's length, so a fixed px keeps
    # clusters alike across speeds (abc's 2 ms at 600 px/s is 1.2 px).
    "displacement": Rule(("px",), "{px} px / |U^|", _displacement),
    # A constant-acceleration filter's process noise density (px^2/s^5) for uniform circular
    # motion: the jerk w^2 |U| that turns the acceleration, squared, over the time 1/w in which it
    # turns, w = 2 pi f. abc's default 4e8 is this at |U^| = 600 px/s and w = 2 pi |U^| / lambda.
    "circular_jerk": Rule(("c", "rate_param"), "{c} w^3 |U^|^2, w = 2 pi {rate_param}", _circular_jerk),
}


def check_settings(table: dict[str, Any], where: str) -> None:
    """Refuse a malformed settings table in one line naming ``where`` (a preset) and the entry."""
    if not isinstance(table, dict) or set(table) - set(KINDS):
        raise ValueError(f"{where}: settings must be a table of {' and '.join(KINDS)}; got {table!r}")
    for kind, plugins in table.items():
        if not isinstance(plugins, dict):
            raise ValueError(f"{where}: settings.{kind} must be a table of plugins; got {plugins!r}")
        for plugin, values in plugins.items():
            if not isinstance(values, dict):
                raise ValueError(f"{where}: settings.{kind}.{plugin} must be a table; got {values!r}")
            for name, value in values.items():
                key = f"{where}: settings.{kind}.{plugin}.{name}"
                if isinstance(value, dict):
                    rule = RULES.get(value.get("rule"))
                    if rule is None:
                        raise ValueError(
                            f"{key}: unknown rule {value.get('rule')!r}; valid: {', '.join(RULES)}"
                        )
                    given = set(value) - {"rule"}
                    if given != set(rule.args):
                        raise ValueError(
                            f"{key}: rule {value['rule']!r} takes {list(rule.args)}; got {sorted(given)}"
                        )
                elif not isinstance(value, bool | int | float | str):
                    raise ValueError(f"{key}: a value must be a number, bool, string or rule; got {value!r}")


def preset_settings(preset: str | None) -> dict[str, Any]:
    """The settings table of a registered preset ({} for none, or a preset not registered here)."""
    from .registry import PRESETS

    if not preset or preset not in PRESETS.names():
        return {}
    return dict(getattr(PRESETS.get(preset), "settings", None) or {})


def _entries(table: dict[str, Any], kind: str, plugin: str) -> dict[str, Any]:
    plugins = table.get(kind) or {}
    return {**plugins.get("*", {}), **plugins.get(plugin, {})}


def sequence_values(
    table: dict[str, Any], kind: str, plugin: str, attrs: dict[str, Any], params: dict[str, Any]
) -> dict[str, Any]:
    """The settings of one plugin on one sequence, rules evaluated (``{}`` where none apply).

    Parameters
    ----------
    table : dict
        A preset's settings (`check_settings`).
    kind, plugin : str
        'detector' or 'tracker', and the plugin's name.
    attrs, params : dict
        The sequence's attributes (``peak_velocity_px_s``, px/s) and generator parameters.

    Raises
    ------
    ValueError
        When a rule lacks what it needs (naming the parameter and the rule).
    """
    out = {}
    for name, value in _entries(table, kind, plugin).items():
        if isinstance(value, dict):
            args = {k: v for k, v in value.items() if k != "rule"}
            try:
                out[name] = RULES[value["rule"]].evaluate(attrs, params, **args)
            except ValueError as exc:
                raise ValueError(f"setting {kind}.{plugin}.{name} (rule {value['rule']!r}) {exc}") from None
        else:
            out[name] = value
    return out


def settings_text(table: dict[str, Any], kind: str, plugin: str) -> str:
    """One plugin's settings as text: 'dt_s = 4 px / |U^|, match_px = 9'."""
    parts = []
    for name, value in sorted(_entries(table, kind, plugin).items()):
        if isinstance(value, dict):
            args = {k: f"{v:g}" if isinstance(v, float) else v for k, v in value.items() if k != "rule"}
            parts.append(f"{name} = {RULES[value['rule']].text.format(**args)}")
        else:
            parts.append(f"{name} = {value:g}" if isinstance(value, float) else f"{name} = {value}")
    return ", ".join(parts)


def describe_settings(table: dict[str, Any]) -> str:
    """A whole table as one line: 'detector (every one): dt_s = 4 px / |U^|; tracker (kalman): ...'."""
    parts = []
    for kind in KINDS:
        for plugin in table.get(kind) or {}:
            who = "every one" if plugin == "*" else plugin
            parts.append(
                f"{kind} ({who}): {settings_text({kind: {plugin: table[kind][plugin]}}, kind, plugin)}"
            )
    return "; ".join(parts)


def with_settings(spec: PluginSpec, values: dict[str, Any], origin: str) -> PluginSpec:
    """``spec`` with the data set's ``values`` under it: only parameters the plugin has and that
    neither a tuned file nor ``--set`` gave (so those win). The spec itself when none apply."""
    keep = {k: v for k, v in values.items() if k in spec.params and k not in spec.overrides}
    if not keep:
        return spec
    try:
        return resolve_plugin(
            spec.kind,
            spec.name,
            {**keep, **spec.overrides},
            tuning=spec.tuning,
            settings={"origin": origin, "params": keep},
        )
    except ValueError as exc:  # a value the plugin refuses: say where it came from
        raise ValueError(f"{origin}'s settings {keep}: {exc}") from None
