"""The ``tune`` command: an Optuna study of one detector x tracker pair (and the filters after it)
on the val split."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from stella_bench.cli.help_format import DefaultsHelpFormatter
from stella_bench.cli.options import add_execution_options, execution_options

__all__ = ["add_tune_command"]


def _default_out(dataset: str, stages: list[str]) -> Path:
    chain = re.sub(r"[^A-Za-z0-9_.+-]", "_", "+".join(stages))
    return Path("stella-tuning") / Path(dataset).resolve().name / chain


def _filter_names(text: str) -> list[str]:
    """``--filters``: comma-separated names (or module:Class), or none."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if names == ["none"] or not names:
        return []
    if "none" in names or "all" in names:
        raise ValueError(f"--filters: give filter names in the order they run, or none; got {text!r}")
    return names


def _cmd_tune(args: argparse.Namespace) -> int:
    from stella_bench.grid.plugin_spec import parse_plugin_sets
    from stella_bench.grid.runner import check_run_options
    from stella_bench.tuning.study import tune

    run_options = execution_options(args)
    check_run_options(**run_options)
    filters = _filter_names(args.filters)
    out = Path(args.out) if args.out else _default_out(args.dataset, [args.detector, args.tracker, *filters])
    result = tune(
        args.dataset,
        out,
        args.detector,
        args.tracker,
        trials=args.trials,
        objectives=args.objective,
        split=args.split,
        seed=args.seed,
        storage=args.storage,
        study_name=args.study,
        space_file=args.space,
        sets=parse_plugin_sets(args.set),
        n_sequences=args.sequences,
        run_options=run_options,
        keep_results=args.keep_results,
        progress=True,
        filters=filters,
    )
    print(
        f"study {result.study_name}: {result.n_complete} trials scored, {result.n_failed} failed "
        f"(storage {result.storage})"
    )
    for best in result.best:
        values = ", ".join(
            f"{o.text} = {v:.6g}" for o, v in zip(result.objectives, best["values"], strict=True)
        )
        print(f"trial {best['trial']}: {values}")
        for name, value in sorted(best["params"].items()):
            print(f"  {name} = {value!r}")
    for path in result.files:
        print(f"params: {path}")
    first = result.files[0]
    print(f"next: stella-bench run {args.dataset} --params {first} --out RESULTS --split test")
    return 0


def add_tune_command(sub) -> None:
    """Add ``tune`` to the CLI's subparsers."""
    p = sub.add_parser(
        "tune",
        help="tune a detector x tracker pair's parameters (and its filters') on the val split (Optuna), "
        "write params.json",
        formatter_class=DefaultsHelpFormatter,
        description="Search the pair's declared parameter ranges (`stella-bench list` shows them; "
        "--space FILE replaces them) with Optuna's TPE sampler, each trial a run on the val split. "
        "The study persists in --storage, so a killed tune resumes, and several processes on one "
        "storage share the study. The test split is never read.",
    )
    p.add_argument("dataset", help="data set folder")
    p.add_argument("--detector", required=True, help="detector name or module:Class")
    p.add_argument("--tracker", required=True, help="tracker name or module:Class")
    p.add_argument(
        "--filters",
        default="none",
        help="track filters after the tracker, in order (comma-separated names or module:Class), tuned "
        "with the pair; or none",
    )
    p.add_argument(
        "--trials", type=int, default=50, help="the study's total trial count (a rerun adds the missing)"
    )
    p.add_argument(
        "--objective",
        default="hota",
        metavar="METRIC[,METRIC...]",
        help="metrics to optimise, each in its own direction (N_tracks/N_GT: distance from 1); several: a "
        "Pareto front",
    )
    p.add_argument(
        "--split", default="val", choices=("val", "train"), help="the sequences trials are scored on"
    )
    p.add_argument("--sequences", type=int, help="only the first N sequences of the split")
    p.add_argument("--seed", type=int, default=0, help="the sampler's seed")
    p.add_argument(
        "--storage",
        help="Optuna storage: a database URL (sqlite:///FILE, postgresql://...) or a journal file "
        "(.log); default: sqlite:///OUT/study.db",
    )
    p.add_argument("--study", help="study name in the storage (default: DETECTOR+TRACKER[+FILTER...])")
    p.add_argument(
        "--space", metavar="FILE", help="JSON or TOML ranges replacing the declared ones (null: fixed)"
    )
    p.add_argument(
        "--out",
        help="folder of the study, the trials' results and params.json (default: "
        "stella-tuning/<data set folder>/<DETECTOR>+<TRACKER>[+<FILTER>...])",
    )
    p.add_argument(
        "--keep-results",
        action="store_true",
        help="keep every trial's cells and detections in OUT/results-K (by default a scored trial's are "
        "deleted: a full-size abc trial stores about 150 MB a sequence)",
    )
    add_execution_options(p, timeout_help="seconds a detection or a cell of a trial may run (0: no limit)")
    p.set_defaults(func=_cmd_tune)
