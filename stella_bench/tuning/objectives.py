"""What a study optimises: registered metrics, each with the direction its spec declares.

A metric that is better higher is maximised, one better lower minimised, and one best at a target
value (N_tracks/N_GT, best at 1) is minimised as its distance from the target. Informational
metrics (counts, skewness) have no direction and cannot be objectives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from stella_bench.reports.columns import metric_specs

__all__ = ["DEFAULT_OBJECTIVE", "Objective", "nondominated", "parse_objectives"]

#: The leaderboard's default order: one score of detection, association and localisation together.
DEFAULT_OBJECTIVE = "hota"


@dataclass(frozen=True)
class Objective:
    """One metric as a study objective.

    Attributes
    ----------
    metric : str
        Registered metric name (``medae_u_rel``).
    direction : {'maximize', 'minimize'}
        Optuna's direction for `value`.
    target : float or None
        For a metric best at a target value: `value` is ``|metric - target|``.
    """

    metric: str
    direction: str
    target: float | None = None

    def value(self, metrics: dict[str, Any]) -> float:
        """The objective's value from pooled metrics (NaN when the metric is undefined)."""
        x = float(metrics[self.metric])
        return abs(x - self.target) if self.target is not None else x

    @property
    def text(self) -> str:
        """'maximize hota', 'minimize |n_tracks_over_n_gt - 1|'."""
        what = f"|{self.metric} - {self.target:g}|" if self.target is not None else self.metric
        return f"{self.direction} {what}"

    def to_dict(self) -> dict[str, Any]:
        return {"metric": self.metric, "direction": self.direction, "target": self.target}


def parse_objectives(text: str | list[str]) -> list[Objective]:
    """``METRIC[,METRIC...]`` as objectives.

    Raises
    ------
    ValueError
        One line naming an unknown or informational metric and the valid ones.
    """
    names = [n.strip() for n in text.split(",")] if isinstance(text, str) else list(text)
    names = [n for n in names if n]
    if not names:
        raise ValueError("--objective: give at least one metric")
    if len(set(names)) != len(names):
        raise ValueError(f"--objective: a metric is named twice in {','.join(names)}")
    specs = metric_specs()
    usable = [n for n, s in specs.items() if s.higher_is_better is not None or s.target is not None]
    out = []
    for name in names:
        spec = specs.get(name)
        if spec is None or name not in usable:
            why = "is not a registered metric" if spec is None else "has no direction (informational)"
            raise ValueError(f"--objective: {name!r} {why}; valid: {', '.join(usable)}")
        if spec.higher_is_better is None:
            out.append(Objective(name, "minimize", float(spec.target)))
        else:
            out.append(Objective(name, "maximize" if spec.higher_is_better else "minimize"))
    return out


def objective_values(objectives: list[Objective], metrics: dict[str, Any]) -> list[float] | None:
    """The objectives' values, or None when one is undefined (NaN: a trial that scored nothing)."""
    values = [o.value(metrics) for o in objectives]
    return None if any(math.isnan(v) for v in values) else values


def nondominated(objectives: list[Objective], rows: list[dict[str, Any]]) -> list[bool]:
    """Which rows lie on the Pareto front of `objectives` (no other row as good everywhere, better once).

    Parameters
    ----------
    objectives : list of Objective
    rows : list of dict
        Pooled metrics per row (a leaderboard's rows, a study's trials).

    Returns
    -------
    list of bool, one per row
        A row with an undefined objective (NaN) is never on the front; rows with equal objective
        values are both on it or both off.
    """
    from stella_bench.reports.html import pareto_front  # the leaderboard figures' own front rule

    if not rows:
        return []
    signs = np.array([1.0 if o.direction == "minimize" else -1.0 for o in objectives])
    costs = np.array([[o.value(row) for o in objectives] for row in rows], float) * signs  # NaN stays NaN
    return [bool(on) for on in pareto_front(costs)]
