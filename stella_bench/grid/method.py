"""What a leaderboard row is: a method, and the one rule that names it.

A method is one of three kinds:

- ``chain``: registered stages run one after another, a detector, then a tracker, then zero or
  more filters, each with its parameters;
- ``pipeline``: one registered plugin that turns a whole sequence into tracks (trackpy on the
  camera's frames);
- ``submission``: a tracks file per sequence scored by ``stella-bench submit`` (nothing runs
  but the filters it names, ``submit --filters``).

Its **label** is what a leaderboard's ``method`` column shows and what a cell's folder is named
after: the stages' labels joined by ``+`` for a chain (``pixelwise+kalman-rts``), the pipeline's
label, or the submission's name (and its filters', ``mine+track-quality``). Its component
columns (``detector``, ``tracker``, ``filters``) hold the stages' labels and are empty where the
kind has no such stage: no stand-in value is ever written in their place.

Results stored before methods were recorded held a pipeline's cell as a detector ``trackpy`` with a
tracker ``pipeline``, and a submission's as a tracker ``external``; `Method.from_record` and
`upgrade_board` read both forms, so such folders and boards keep working unconverted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "COMPONENT_COLUMNS",
    "KINDS",
    "LEGACY_TRACKERS",
    "METHOD_COLUMNS",
    "Method",
    "upgrade_board",
]

#: The kinds of method, in the order a board lists their names.
KINDS = ("chain", "pipeline", "submission")
#: A row's stages, each empty where its method has none (``filters``: their labels joined by '+').
COMPONENT_COLUMNS = ("detector", "tracker", "filters")
#: A leaderboard's columns that say what its row is.
METHOD_COLUMNS = ("method", "kind", *COMPONENT_COLUMNS)
#: Joins a chain's stage labels into its method label.
STAGE_SEPARATOR = "+"
#: The tracker labels older results and boards stored in place of a method's kind.
LEGACY_TRACKERS = {"pipeline": "pipeline", "external": "submission"}


@dataclass(frozen=True)
class Method:
    """A leaderboard row's method: its kind, its label and its stages' labels.

    Build one with `chain`, `pipeline` or `submission`; `from_record` reads a stored cell's.
    """

    kind: str
    label: str
    detector: str = ""
    tracker: str = ""
    filters: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"method kind must be one of {', '.join(KINDS)}; got {self.kind!r}")
        if not isinstance(self.label, str) or not self.label:
            raise ValueError(f"a method needs a non-empty label; got {self.label!r}")
        if self.kind != "chain" and (self.detector or self.tracker):
            raise ValueError(f"a {self.kind} method has no detector or tracker")
        if self.kind == "pipeline" and self.filters:
            raise ValueError("a pipeline method has no filters")

    @classmethod
    def chain(cls, detector: str, tracker: str, filters: tuple[str, ...] | list[str] = ()) -> Method:
        """A detector, a tracker and zero or more filters, by their labels."""
        stages = (detector, tracker, *filters)
        if not all(isinstance(s, str) and s for s in stages):
            raise ValueError(f"a chain's stages need non-empty labels; got {list(stages)!r}")
        return cls("chain", STAGE_SEPARATOR.join(stages), detector, tracker, tuple(filters))

    @classmethod
    def pipeline(cls, label: str) -> Method:
        """A whole-sequence pipeline, by its label."""
        return cls("pipeline", label)

    @classmethod
    def submission(cls, name: str, filters: tuple[str, ...] | list[str] = ()) -> Method:
        """A submitted tracks file per sequence, by the name it was submitted under, and the
        filters run on it (by their labels)."""
        if not all(isinstance(f, str) and f for f in filters):
            raise ValueError(f"a submission's filters need non-empty labels; got {list(filters)!r}")
        return cls("submission", STAGE_SEPARATOR.join((name, *filters)), filters=tuple(filters))

    @property
    def stages(self) -> tuple[str, ...]:
        """The labels the method's cell folder is named by (`stella_bench.grid.results`)."""
        if self.kind == "chain":
            return (self.detector, self.tracker, *self.filters)
        if self.filters:  # a submission filtered: its name, then its filters
            return (self.label[: -len(STAGE_SEPARATOR.join(self.filters)) - 1], *self.filters)
        return (self.label,)

    def columns(self) -> dict[str, str]:
        """The method's leaderboard columns (`METHOD_COLUMNS`)."""
        return {
            "method": self.label,
            "kind": self.kind,
            "detector": self.detector,
            "tracker": self.tracker,
            "filters": STAGE_SEPARATOR.join(self.filters),
        }

    def record(self) -> dict[str, Any]:
        """The method as a cell record stores it (``cell.json``'s ``method``)."""
        return {**self.columns(), "filters": list(self.filters)}

    @classmethod
    def from_labels(cls, detector: str, tracker: str) -> Method:
        """The method an older record or board named by a detector and a tracker label: a chain,
        or where the tracker is a stand-in (`LEGACY_TRACKERS`), the pipeline or submission named
        by the detector label."""
        kind = LEGACY_TRACKERS.get(tracker)
        return cls(kind, detector) if kind is not None else cls.chain(detector, tracker)

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> Method:
        """The method of a stored cell record, of either form (see the module docstring).

        Raises
        ------
        ValueError
            When the record names no method.
        """
        held = record.get("method")
        if isinstance(held, dict):
            kind = held.get("kind")
            if kind == "chain":
                return cls.chain(held.get("detector", ""), held.get("tracker", ""), held.get("filters") or ())
            return cls(kind, held.get("method", ""), filters=tuple(held.get("filters") or ()))
        detector, tracker = record.get("detector_label"), record.get("tracker_label")
        if not detector or not tracker:
            raise ValueError("the cell record names no method (no 'method', nor detector and tracker labels)")
        if record.get("kind") == "cell":  # a grid cell's: a chain, whatever its tracker is named
            return cls.chain(detector, tracker)
        return cls.from_labels(detector, tracker)


def upgrade_board(table: pd.DataFrame) -> pd.DataFrame:
    """A leaderboard table written before methods were recorded, in today's columns (unchanged
    where it has a ``method`` column): each row's method and kind from its detector and tracker
    columns, the stand-in trackers ``pipeline`` and ``external`` emptied."""
    import pandas as pd

    if "method" in table.columns or not {"detector", "tracker"} <= set(table.columns):
        return table
    methods = [
        Method.from_labels(str(d), str(t)) for d, t in zip(table["detector"], table["tracker"], strict=True)
    ]
    new = pd.DataFrame([m.columns() for m in methods], index=table.index, columns=list(METHOD_COLUMNS))
    rest = table.drop(columns=["detector", "tracker"])
    at = list(rest.columns).index("split") + 1 if "split" in rest.columns else 0
    return pd.concat([rest.iloc[:, :at], new, rest.iloc[:, at:]], axis=1)
