"""The Pareto front of leaderboard rows over the paper's four scores, and how far each is from the
all-four target of the tuning issue (MedAE_xy <= 0.30 px, MedAE_u/|U^| <= 1 %, t_covered >= 0.97,
N_tracks/N_GT <= 1.1).

    python benchmarks/pareto_front.py leaderboards/abc/tuned/leaderboard.csv [MORE.csv ...]

Rows of several boards are pooled (use boards of one data set and split: the script refuses a mix).
A row is on the front when no other row is as good on every score and better on one
(`stella_bench.tuning.objectives.nondominated`; N_tracks/N_GT counts as its distance from 1).
"""

from __future__ import annotations

import argparse
import sys

import pandas as pd

from stella_bench.tuning.objectives import nondominated, parse_objectives

SCORES = "medae_xy,medae_u_rel,t_covered,n_tracks_over_n_gt"
#: The tuning issue's all-four target: score -> (comparison, bound).
TARGET = {
    "medae_xy": ("<=", 0.30),
    "medae_u_rel": ("<=", 0.01),
    "t_covered": (">=", 0.97),
    "n_tracks_over_n_gt": ("<=", 1.1),
}


def meets(score: str, value: float) -> bool:
    op, bound = TARGET[score]
    return value <= bound if op == "<=" else value >= bound


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("boards", nargs="+", help="leaderboard.csv files")
    ap.add_argument("--scores", default=SCORES, help=f"metrics of the front (default {SCORES})")
    args = ap.parse_args(argv)
    table = pd.concat([pd.read_csv(b) for b in args.boards], ignore_index=True)
    if table[["dataset", "split"]].drop_duplicates().shape[0] != 1:
        print("pareto_front: the boards mix data sets or splits", file=sys.stderr)
        return 2
    table = table[table["status"] == "ok"].drop_duplicates(["detector", "tracker"]).reset_index(drop=True)
    objectives = parse_objectives(args.scores)
    names = [o.metric for o in objectives]
    front = table[nondominated(objectives, table[names].to_dict("records"))].copy()
    front["targets_met"] = [sum(meets(s, r[s]) for s in names if s in TARGET) for _, r in front.iterrows()]
    front = front.sort_values(["targets_met", "hota"], ascending=False)
    d, s = table["dataset"].iloc[0], table["split"].iloc[0]
    print(f"Pareto front over {', '.join(names)}: {len(front)} of {len(table)} rows ({d}, split {s})\n")
    print("| detector | tracker | " + " | ".join(names) + " | targets met | hota |")
    print("|---" * (len(names) + 4) + "|")
    for _, r in front.iterrows():
        cells = [f"{r[n]:.4g}" + ("" if n not in TARGET or meets(n, r[n]) else " x") for n in names]
        print(
            f"| {r['detector']} | {r['tracker']} | "
            + " | ".join(cells)
            + f" | {r['targets_met']}/{len(names)} | {r['hota']:.3f} |"
        )
    print("\n(x: misses its target)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
