"""Whether two data sets (or two sequence files) hold the same events and ground truth, byte for byte.

For a change that must not move the data (a refactor of the generator): generate the same preset
and seed before and after, then

    python benchmarks/same_data.py OLD_FOLDER NEW_FOLDER

Per sequence it compares every event column and every ground-truth column as arrays (dtype,
shape, bytes) and lists the file attributes that differ (which a change of the stored layout is
allowed to move). Exits 1 when any array differs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import h5py
import numpy as np

import stella_bench  # noqa: F401 (registers the HDF5 filters the sequence files use)
from stella_bench.data.sequence import flat_params


def _arrays(handle: h5py.File) -> dict[str, np.ndarray]:
    out = {}
    for group in ("events", "ground_truth", "frames", "camera"):
        if group not in handle:
            continue
        node = handle[group]
        if isinstance(node, h5py.Dataset):
            out[group] = node[()]
        else:
            out.update({f"{group}/{name}": node[name][()] for name in node})
    return out


def _attrs(handle: h5py.File) -> dict:
    import json

    attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in handle.attrs.items()}
    if isinstance(attrs.get("params"), str):
        attrs["params"] = flat_params(json.loads(attrs["params"]))
    return attrs


def compare(old: Path, new: Path) -> tuple[list[str], list[str]]:
    """(arrays that differ, attributes that differ) between two sequence files."""
    with h5py.File(old, "r") as a, h5py.File(new, "r") as b:
        xa, xb = _arrays(a), _arrays(b)
        arrays = sorted(
            name
            for name in set(xa) | set(xb)
            if name not in xa
            or name not in xb
            or xa[name].dtype != xb[name].dtype
            or xa[name].shape != xb[name].shape
            or xa[name].tobytes() != xb[name].tobytes()
        )
        aa, ab = _attrs(a), _attrs(b)
    attrs = sorted(k for k in set(aa) | set(ab) if k != "params" and str(aa.get(k)) != str(ab.get(k)))
    pa, pb = aa.get("params", {}), ab.get("params", {})
    attrs += sorted(f"params.{k}" for k in set(pa) | set(pb) if pa.get(k) != pb.get(k))
    return arrays, attrs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    args = parser.parse_args(argv)
    pairs = (
        [(f, args.new / f.name) for f in sorted(args.old.glob("seq_*.h5"))]
        if args.old.is_dir()
        else [(args.old, args.new)]
    )
    if not pairs:
        print(f"{args.old}: no seq_*.h5 files", file=sys.stderr)
        return 2
    failed = 0
    for old, new in pairs:
        arrays, attrs = compare(old, new)
        failed += bool(arrays)
        with h5py.File(old, "r") as handle:
            n_events = handle["events/t"].shape[0]
        verdict = "SAME events and ground truth" if not arrays else f"DIFFER: {', '.join(arrays)}"
        moved = ", ".join(attrs) or "none"
        print(f"{old.name}: {n_events:,} events, {verdict}; attributes that differ: {moved}")
    print(f"{len(pairs) - failed} of {len(pairs)} sequences identical")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
