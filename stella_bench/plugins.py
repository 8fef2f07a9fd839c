"""The plugin author's API: everything a detector, tracker, filter or pipeline of another package
imports.

The names here are the public line (frozen by ``tests/test_public_api.py``); the modules behind
them (`stella_bench.grid.plugins`, `stella_bench.data`) may move without a plugin noticing.

- the bases `Detector`, `Tracker`, `Filter` and `Pipeline`, with `SequenceInput` (what a pipeline sees of
  a sequence) and `INPUTS` (what it may declare it reads); each base declares its optional hooks
  with their defaults (``unavailable_reason``, ``fingerprint``, ``corrects_lead``, ``train``,
  ``shared_tables``, ``cross_cpu_rtol``);
- `param` (a ``Params`` field with its unit and meaning), `Range` (its search range for
  ``stella-bench tune``) and `check_fields` (the usual range checks of ``__post_init__``);
- `measurements`, the rows of a cluster table a tracker measures;
- the tables: `EventStream` (what a detector reads), `CLUSTER_COLUMNS` and `TRACK_COLUMNS`
  (what it and a tracker return) and `empty_table`.

The conformance kit for a plugin's own tests is `stella_bench.testing`.

Examples
--------
>>> from dataclasses import dataclass
>>> from stella_bench.plugins import CLUSTER_COLUMNS, Detector, Range, empty_table, param
>>> @dataclass(frozen=True)
... class NothingParams:
...     eps_px: float = param(4.0, "px", "neighbourhood radius", search=Range(1.0, 8.0))
>>> class Nothing(Detector):
...     name = "nothing"
...     description = "finds no particle"
...     Params = NothingParams
...     def _detect(self, events):
...         return empty_table(CLUSTER_COLUMNS)
>>> Nothing(eps_px=3).params.eps_px
3.0
"""

from __future__ import annotations

from stella_bench.data.events import EventStream
from stella_bench.data.schema import CLUSTER_COLUMNS, TRACK_COLUMNS, empty_table
from stella_bench.grid.plugins import (
    INPUTS,
    Detector,
    Filter,
    Pipeline,
    SequenceInput,
    Tracker,
    check_fields,
    measurements,
    param,
)
from stella_bench.grid.search_space import Range

__all__ = [
    "CLUSTER_COLUMNS",
    "INPUTS",
    "TRACK_COLUMNS",
    "Detector",
    "EventStream",
    "Filter",
    "Pipeline",
    "Range",
    "SequenceInput",
    "Tracker",
    "check_fields",
    "empty_table",
    "measurements",
    "param",
]
