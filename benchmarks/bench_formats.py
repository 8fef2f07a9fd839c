"""EVT 3.0 decoding throughput against the ``evt3`` package, and peak memory decoding a 1 GB file.

Run on demand: ``python benchmarks/bench_formats.py [--sequence FILE.h5] [--tiles 3]``. The events
of one full-scale ``abc`` sequence (generated unless ``--sequence`` names one) are tiled in time to
at least 20 M events and written as EVT 3.0; each decoder reads the file ``--repeat`` times
(median reported, each checked for the event count), ours with numba and with numpy, and ``evt3``
when it is installed (``pip install evt3``), all in the same run. Then the words are tiled to a
file of at least 1 GB, which a fresh process streams through `iter_raw` while its peak RSS is read.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from _timing import print_machine, timed  # noqa: E402

from stella_bench import EventStream, open_sequence  # noqa: E402
from stella_bench.formats import read_events, write_events  # noqa: E402
from stella_bench.formats.raw import iter_raw  # noqa: E402

# VmHWM, not ru_maxrss: a child's ru_maxrss starts from its parent's RSS at fork and exec keeps it.
_STREAM = """
import sys
from stella_bench.formats.raw import iter_raw
n = sum(len(c.t) for c in iter_raw(sys.argv[1])[1])
hwm = [line for line in open("/proc/self/status") if line.startswith("VmHWM:")][0].split()[1]
print(n, int(hwm) / 1024)
"""


def source_events(path: str | None) -> EventStream:
    if path:
        with open_sequence(path) as seq:
            return seq.events()
    from stella_bench.generators import resolve_params
    from stella_bench.generators.dataset_gen import sequence_seed
    from stella_bench.generators.sequence_gen import generate_sequence

    events, _, _, _, _ = generate_sequence(resolve_params({}), sequence_seed(0, 0))
    return events


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sequence", help="a sequence file to tile (default: generate one abc sequence)")
    parser.add_argument("--min-events", type=int, default=20_000_000, help="events in the timed file")
    parser.add_argument("--repeat", type=int, default=3, help="runs per decoder (median reported)")
    parser.add_argument("--big-gb", type=float, default=1.0, help="size of the streamed file in GB")
    args = parser.parse_args()
    print_machine()

    base = source_events(args.sequence)
    tiles = -(-args.min_events // len(base))
    span = int(base.t[-1]) + 1
    events = EventStream(
        np.tile(base.x, tiles),
        np.tile(base.y, tiles),
        np.concatenate([base.t + k * span for k in range(tiles)]),
        np.tile(base.p, tiles),
        base.width,
        base.height,
    )
    n = len(events)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "tiled.raw"
        write_s, _ = timed(lambda: write_events(path, events), 1)
        size = path.stat().st_size
        mb = size / 1e6
        print(f"file: {n:,} events over {events.t[-1] / 1e6:.1f} s, {mb:.0f} MB ({size / n:.2f} B/event)")
        print(f"write (ours):         {write_s:6.2f} s  {n / write_s / 1e6:6.1f} M events/s")
        read_events(path)  # loads numba's compiled kernel

        def ours():
            decoded = read_events(path)
            assert len(decoded) == n
            return decoded

        def ours_numpy():
            _, chunks = iter_raw(path, numpy_only=True)
            count = sum(len(c.t) for c in chunks)
            assert count == n
            return count

        results = {
            "ours (numba)": timed(ours, args.repeat)[0],
            "ours (numpy)": timed(ours_numpy, args.repeat)[0],
        }
        try:
            import evt3

            def theirs():
                decoded = evt3.decode_file(str(path))
                assert len(decoded.x) == n
                return decoded

            results["evt3 package"] = timed(theirs, args.repeat)[0]
        except ImportError:
            print("evt3 package not installed: pip install evt3 to compare")
        reference = results.get("evt3 package")
        for name, seconds in results.items():
            ratio = f"  {seconds / reference:4.2f} x evt3's time" if reference else ""
            print(f"decode {name:<14} {seconds:6.2f} s  {n / seconds / 1e6:6.1f} M events/s{ratio}")

        # Peak memory streaming a file of at least --big-gb: the words tiled (times repeat, which
        # the decoder takes as loops; the memory does not depend on it).
        header_end = size - (len(path.read_bytes()) - path.read_bytes().index(b"% end\n") - len(b"% end\n"))
        body = path.read_bytes()[header_end:]
        big = Path(tmp) / "big.raw"
        copies = int(np.ceil(args.big_gb * 1e9 / len(body)))
        with open(big, "wb") as f:
            f.write(path.read_bytes()[:header_end])
            for _ in range(copies):
                f.write(body)
        out = subprocess.run(
            [sys.executable, "-c", _STREAM, str(big)], capture_output=True, text=True, check=True
        )
        count, rss = out.stdout.split()
        print(
            f"stream {big.stat().st_size / 1e9:.2f} GB: {int(count):,} events, peak RSS {float(rss):.0f} MB"
        )


if __name__ == "__main__":
    main()
