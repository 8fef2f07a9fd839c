"""Score a new detector x tracker pair against a baseline method on the same data.

The baseline is a method (`stella_bench.grid.method`): a registered pair, a pipeline, or a
submission stored in the results folder. Both run through the same grid machinery (cached results
are reused), are pooled over the same sequences, and get bootstrap intervals over sequences for
every metric. A metric counts as worse only when the new pair's value is worse than the
baseline's and the two intervals do not overlap: a difference inside the sequences' own spread is
not evidence.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stella_bench.data.dataset import open_dataset
from stella_bench.grid.method import STAGE_SEPARATOR, Method
from stella_bench.grid.registry import DETECTORS, FILTERS, PIPELINES, TRACKERS
from stella_bench.grid.results import iter_cells
from stella_bench.grid.runner import data_faults, plan_grid, resolve_names, run_grid
from stella_bench.reports.columns import DEFAULT_SORT, metric_specs
from stella_bench.reports.leaderboard import build_leaderboard, sort_key

__all__ = [
    "DEFAULT_BASELINE",
    "Comparison",
    "better_metrics",
    "committed_best_pair",
    "compare_pairs",
    "parse_method",
    "parse_pair",
    "worse_metrics",
]

#: STELLA's default pipeline, the baseline when a results folder has no leaderboard to pick from.
DEFAULT_BASELINE = ("dbscan", "kalman")
#: Fewer sequences than this give bootstrap intervals that collapse (one sequence: a point), so a
#: difference "beyond the intervals" is noise: `--fail-if-worse` refuses to judge on them.
MIN_SEQUENCES_FOR_INTERVALS = 3
#: The committed leaderboards of a checkout (absent from an installed wheel): a data set that one
#: of them was made from gets its best registered pair as the default baseline.
COMMITTED_BOARDS = Path(__file__).resolve().parents[2] / "leaderboards"


def split_size(dataset_dir: str | os.PathLike, split: str, n_sequences: int | None = None) -> int:
    """How many sequences a comparison on ``split`` (first ``n_sequences``) pools."""
    entries = open_dataset(dataset_dir).sequences(None if split == "all" else split)
    return len(entries[:n_sequences])


def parse_pair(text: str, option: str = "--baseline") -> tuple[str, str]:
    """``DETECTOR+TRACKER`` (or ``DETECTOR/TRACKER``; names or module:Class) as a pair;
    ``option`` names it in the error."""
    method = parse_method(text, option)
    if method.kind != "chain" or method.filters:
        raise ValueError(f"{option} must be DETECTOR+TRACKER; got {text!r}")
    return method.detector, method.tracker


def parse_method(text: str, option: str = "--baseline") -> Method:
    """A method named on the command line: ``DETECTOR+TRACKER`` (a chain), a registered
    pipeline's name, or else a submission's name. The older ``DETECTOR/TRACKER``,
    ``PIPELINE/pipeline`` and ``NAME/external`` are read too (`Method.from_labels`). ``option``
    names it in the error."""
    text = text.strip() if isinstance(text, str) else ""
    wanted = f"{option} must be DETECTOR+TRACKER, a pipeline or a submission's name; got {text!r}"
    first, slash, second = text.partition("/")
    if slash:
        if not first or not second:
            raise ValueError(wanted)
        return Method.from_labels(first, second)
    detector, plus, rest = text.partition(STAGE_SEPARATOR)
    if plus:
        stages = rest.split(STAGE_SEPARATOR)
        if not detector or not all(stages):
            raise ValueError(f"{option} must be DETECTOR+TRACKER; got {text!r}")
        if _is_filtered_submission(detector, stages):
            return Method.submission(detector, stages)
        return Method.chain(detector, stages[0], stages[1:])
    if not text:
        raise ValueError(wanted)
    return Method.pipeline(text) if text in PIPELINES.names() else Method.submission(text)


def _is_filtered_submission(first: str, rest: list[str]) -> bool:
    """``NAME+FILTER...``: a submission filtered (``submit --filters``), where NAME is no detector
    (registered or ``module:Class``) and every later stage is a registered filter."""
    return ":" not in first and first not in DETECTORS.names() and all(f in FILTERS.names() for f in rest)


@dataclass
class Comparison:
    """The two pairs' pooled metrics and intervals, by metric name."""

    new: dict[str, Any]
    baseline: dict[str, Any]
    intervals_new: dict[str, tuple[float, float]]
    intervals_baseline: dict[str, tuple[float, float]]
    baseline_method: Method
    baseline_reason: str
    n_sequences: int
    #: The new pair, by its stages' labels (``pixelwise[tuned]+kalman``, ...).
    new_method: Method | None = None


def best_registered_pair(
    results_dir: str | os.PathLike, split: str, sort: str = DEFAULT_SORT
) -> tuple[str, str] | None:
    """The best fully ``ok`` pair of registered plugins (default parameters) stored in ``results_dir``."""
    if not (Path(results_dir) / "store.json").is_file() or not any(iter_cells(results_dir)):
        return None
    table = build_leaderboard(results_dir, split=split, sort=sort, n_boot=1)
    registered = (
        (table["kind"] == "chain")
        & table["detector"].isin(DETECTORS.names())
        & table["tracker"].isin(TRACKERS.names())
    )
    scored = table[registered & (table["status"] == "ok") & table[sort].notna()]
    if scored.empty:
        return None
    return str(scored["detector"].iloc[0]), str(scored["tracker"].iloc[0])


def committed_best_pair(dataset_dir: str | os.PathLike, boards: Path | None = None):
    """(pair, board file) of the best fully ``ok`` registered pair that can run here on a
    committed leaderboard made from the same data set (its name and generator version), or None."""
    import json

    boards = COMMITTED_BOARDS if boards is None else boards
    manifest = open_dataset(dataset_dir).manifest
    generator = f"{manifest.generator} {manifest.generator_version}"
    if not boards.is_dir():
        return None
    for board in sorted(boards.glob("**/leaderboard.json")):
        meta = json.loads(board.read_text(encoding="utf-8"))
        if meta.get("dataset") != manifest.name or meta.get("generator") != generator:
            continue
        for row in meta.get("rows", []):  # best first
            detector, tracker = row.get("detector"), row.get("tracker")
            ok = row.get("status") == "ok" and not row.get("tuning") and row.get("kind", "chain") == "chain"
            registered = detector in DETECTORS.names() and tracker in TRACKERS.names()
            if ok and registered and DETECTORS.unavailable(detector) is None:
                return (str(detector), str(tracker)), board
    return None


def default_baseline(results_dir: str | os.PathLike, dataset_dir, split: str) -> tuple[Method, str]:
    """The baseline when none is given, and why: the best registered pair stored in the results
    folder, else that of a committed board of the same data set, else STELLA's default pipeline."""
    best = best_registered_pair(results_dir, split)
    if best is not None:
        return Method.chain(*best), f"the best registered pair by {DEFAULT_SORT} stored in {results_dir}"
    committed = committed_best_pair(dataset_dir)
    if committed is not None:
        pair, board = committed
        why = f"the best registered pair by {DEFAULT_SORT} on the committed board {board}"
        return Method.chain(*pair), why
    return Method.chain(*DEFAULT_BASELINE), (
        f"STELLA's default pipeline: {results_dir} holds no results of registered pairs to pick "
        "the best from, nor is there a committed board of this data set (pass --baseline D+T, or "
        "--out the folder of an earlier run)"
    )


def _method_scores(results_dir, split: str, label: str, n_boot: int, sequences=None):
    """Pooled metrics, intervals and the sequences of the stored cells of the method ``label``
    (only those of ``sequences`` when given; each of them must be there)."""
    from stella_bench.grid.tasks import load_scores
    from stella_bench.metrics import pool
    from stella_bench.metrics.intervals import bootstrap_intervals

    cells = [
        c
        for c in iter_cells(results_dir)
        if c["method"]["method"] == label
        and (split == "all" or c["split"] == split)
        and (sequences is None or c["sequence"] in sequences)
    ]
    held = {c["sequence"] for c in cells}
    lacking = sorted(set(sequences or ()) - held)
    if not cells or lacking:
        which = f"sequence {lacking[0]} (of {len(lacking)})" if lacking else f"split {split!r}"
        raise ValueError(f"{results_dir} holds no results of {label} on {which}")
    bad = [c for c in cells if c["status"] != "ok"]
    if bad:
        first = bad[0]
        error = (first.get("error") or {}).get("message", "")
        raise ValueError(
            f"{label} is {first['status']} on {len(bad)} of {len(cells)} sequences "
            f"(first: {first['sequence']}: {error}); see {first['path']}"
        )
    scores = [load_scores(c["path"]) for c in sorted(cells, key=lambda c: c["sequence"])]
    return pool(scores), bootstrap_intervals(scores, n_boot=n_boot), held


def compare_pairs(
    dataset_dir: str | os.PathLike,
    results_dir: str | os.PathLike,
    detector: str,
    tracker: str,
    *,
    baseline: str | None = None,
    sets: dict | None = None,
    tuned: tuple | None = None,
    filters: list | None = None,
    split: str = "test",
    n_sequences: int | None = None,
    n_boot: int = 1000,
    run_options: dict[str, Any] | None = None,
    progress: bool = True,
) -> Comparison:
    """Run (or reuse) the new pair and the baseline on the data set and compare them.

    ``tuned`` is the new chain's (detector, tracker, filters) specs when they come from a tuned
    params file (`stella_bench.tuning.params_file.tuned_specs`, ``--set`` applied): then
    ``detector`` and ``tracker`` are their names and ``sets`` is not used again. ``filters``
    (specs from `resolve_names`, or the tuned file's) run after the new pair's tracker: the new
    method is that chain."""
    sets = sets or {}
    filters = tuple(filters or ())
    filter_names = {("filter", f.name) for f in filters}
    for kind, name in sets:
        if (kind, name) not in (("detector", detector), ("tracker", tracker), *filter_names):
            raise ValueError(f"--set {kind}.{name}...: {name!r} is not the {kind} being scored")
    if tuned is not None:
        new_det, new_trk = tuned[0], tuned[1]
    else:
        new_det = resolve_names(
            "detector", [detector], {k: v for k, v in sets.items() if k == ("detector", detector)}
        )[0]
        new_trk = resolve_names(
            "tracker", [tracker], {k: v for k, v in sets.items() if k == ("tracker", tracker)}
        )[0]
    if baseline is not None:
        method, reason = parse_method(baseline), "given"
    else:
        method, reason = default_baseline(results_dir, dataset_dir, split)
    runs = [([new_det], [new_trk], [], filters)]
    if method.kind == "pipeline":
        spec = resolve_names("pipeline", [method.label], {})[0]
        runs.append(([], [], [spec], ()))
        method = Method.pipeline(spec.label)
    elif method.kind == "chain":  # a submission (`stella-bench submit`) is read, not run
        det = resolve_names("detector", [method.detector], {})[0]
        trk = resolve_names("tracker", [method.tracker], {})[0]
        base_filters = tuple(resolve_names("filter", list(method.filters), {}))
        runs.append(([det], [trk], [], base_filters))
        method = Method.chain(det.label, trk.label, [f.label for f in base_filters])
    for dets, trks, pipes, chain in runs:
        plan = plan_grid(
            dataset_dir,
            results_dir,
            dets,
            trks,
            pipelines=pipes,
            filter_chains=[chain],
            require_inputs=True,
            split=split,
            n_sequences=n_sequences,
        )
        run_grid(plan, progress=progress, **(run_options or {}))
        faults = data_faults(plan)
        if faults:  # the data, not the plugin: no comparison on it means anything
            raise ValueError("; ".join(faults))
    new_method = Method.chain(new_det.label, new_trk.label, [f.label for f in filters])
    new, new_iv, held = _method_scores(results_dir, split, new_method.label, n_boot)
    base, base_iv, _ = _method_scores(results_dir, split, method.label, n_boot, sequences=held)
    return Comparison(new, base, new_iv, base_iv, method, reason, len(held), new_method)


def verdict(comparison: Comparison, metric: str) -> str | None:
    """'better' or 'worse' where the new pair's value is better or worse than the baseline's and
    the two intervals are apart; None inside the sequences' spread, for an undefined value, and for
    an informational metric (no better direction)."""
    try:
        how, target = sort_key(metric)
    except ValueError:  # informational: neither better nor worse
        return None
    a, b = comparison.new[metric], comparison.baseline[metric]
    (alo, ahi), (blo, bhi) = comparison.intervals_new[metric], comparison.intervals_baseline[metric]
    if any(isinstance(v, float) and math.isnan(v) for v in (a, b)):
        return None
    apart = ahi < blo or alo > bhi
    if not apart or a == b:
        return None
    if how == "desc":
        new_ahead = a > b
    elif how == "asc":
        new_ahead = a < b
    else:  # best at a target: nearer to it
        new_ahead = abs(a - target) < abs(b - target)
    return "better" if new_ahead else "worse"


def worse_metrics(comparison: Comparison, metrics: list[str]) -> list[str]:
    """The named metrics on which the new pair is worse beyond both intervals (informational
    metrics, which have no better direction, are never worse)."""
    return [m for m in metrics if verdict(comparison, m) == "worse"]


def better_metrics(comparison: Comparison, metrics: list[str]) -> list[str]:
    """The named metrics on which the new pair is better beyond both intervals."""
    return [m for m in metrics if verdict(comparison, m) == "better"]


def check_fail_metrics(names: list[str]) -> list[str]:
    """Refuse ``--fail-if-worse`` metrics that are unknown or have no better direction."""
    specs = metric_specs()
    for name in names:
        if name not in specs:
            raise ValueError(f"--fail-if-worse: unknown metric {name!r}; valid: {', '.join(specs)}")
        spec = specs[name]
        if spec.higher_is_better is None and spec.target is None:
            raise ValueError(
                f"--fail-if-worse: {name!r} is informational (neither higher nor lower is better)"
            )
    return names
