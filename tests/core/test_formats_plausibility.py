"""RAW streams: noise behind a valid header is refused in one line, a camera-like stream with a few
bad words is read with one warning counting them, and our own files read without any."""

from __future__ import annotations

import numpy as np
import pytest

from stella_bench.cli import main
from stella_bench.data.events import EventStream
from stella_bench.errors import DataFileError
from stella_bench.formats import read_events, write_events
from stella_bench.formats.plausibility import RawAnomalyWarning

W, H = 1280, 720
HEADERS = {
    "3.0": "% evt 3.0\n% format EVT3;height=720;width=1280\n% end\n",
    "2.0": "% evt 2.0\n% format EVT2;height=720;width=1280\n% end\n",
    "2.1": "% evt 2.1\n% format EVT21;height=720;width=1280\n% end\n",
}


def noise_file(tmp_path, evt: str, n_bytes: int = 400_000, seed: int = 0):
    path = tmp_path / f"noise{evt}.raw"
    noise = np.random.default_rng(seed).integers(0, 256, n_bytes, dtype=np.uint8).tobytes()
    path.write_bytes(HEADERS[evt].encode() + noise)
    return path


@pytest.mark.parametrize("evt", ["3.0", "2.0", "2.1"])
@pytest.mark.parametrize("seed", [0, 1])
def test_random_bytes_behind_a_valid_header_are_refused(tmp_path, evt, seed):
    with pytest.raises(
        DataFileError, match=rf"is not a plausible EVT {evt} stream: in its first [\d,]+ words"
    ):
        read_events(noise_file(tmp_path, evt, seed=seed))


def test_convert_and_import_of_noise_write_nothing(tmp_path, capsys):
    noise = noise_file(tmp_path, "3.0", n_bytes=2_000_000)
    assert main(["convert", str(noise), str(tmp_path / "out.h5")]) == 2
    assert main(["import", str(noise), "--out", str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and err.count("words of a reserved type") == 2 and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["noise3.0.raw"]


def _camera_like_evt3(n_steps: int = 3000, seed: int = 0) -> list[int]:
    """What an IMX636 sends: a TIME_HIGH every 16 us (repeating its value), TIME_LOW words that
    step back by a few us now and then, rows of events as ADDR_X and 12-12-8 vector triplets,
    EM rows, triggers, and OTHERS / CONTINUED words; the 24-bit time base loops once."""
    rng = np.random.default_rng(seed)
    words = []
    t0 = (1 << 24) - 1500 * 16  # so that the loop at 2^24 us falls inside the stream
    for k in range(n_steps):
        t = t0 + 16 * k
        words += [0x8000 | ((t >> 12) & 0xFFF), 0x6000 | (t & 0xFFF)]
        if k % 7 == 3:
            words.append(0x6000 | ((t - 3) & 0xFFF))  # a TIME_LOW a few us back
        y = int(rng.integers(0, H))
        words.append(0x0000 | y)
        base = int(rng.integers(0, W - 32))
        words += [
            0x3000 | (1 << 11) | base,
            0x4000 | int(rng.integers(1, 1 << 12)),
            0x4000 | 0x5,
            0x5000 | 0x3,
        ]
        words.append(0x2000 | int(rng.integers(0, W)))
        if k % 50 == 0:
            words += [0x1000 | 3, 0x2000 | 5, 0x0000 | y]  # an EM row, then back to CD
        if k % 100 == 0:
            words += [0xA000 | (1 << 8) | (k // 100 % 2), 0xE000 | 0x123, 0x7000 | 0x456, 0xF000 | 0x789]
    return words


def test_a_camera_like_stream_reads_without_a_warning(tmp_path):
    path = tmp_path / "cam.raw"
    path.write_bytes(HEADERS["3.0"].encode() + np.asarray(_camera_like_evt3(), "<u2").tobytes())
    events = read_events(path)  # pytest turns any warning into an error
    assert len(events) > 3000 * 10 and events.t[-1] > (1 << 24)  # the loop was counted, not a jump


def test_a_few_bad_words_are_read_with_one_warning_counting_them(tmp_path):
    words = _camera_like_evt3()
    for k, at in enumerate(range(1000, 1000 + 40 * 150, 150)):  # 40 reserved words among 30,000+
        words.insert(at, 0x9000 | k)
    path = tmp_path / "cam.raw"
    path.write_bytes(HEADERS["3.0"].encode() + np.asarray(words, "<u2").tobytes())
    with pytest.warns(RawAnomalyWarning, match="with 40 words of a reserved type, 0 coordinates outside"):
        events = read_events(path)
    assert len(events) > 3000 * 10


@pytest.mark.parametrize("name", ["a.raw", "a2.raw"])
def test_our_own_files_read_without_a_warning(tmp_path, name):
    rng = np.random.default_rng(2)
    n = 20_000
    events = EventStream(
        rng.integers(0, W, n), rng.integers(0, H, n), np.sort(rng.integers(0, 40_000_000, n)),
        rng.integers(0, 2, n), W, H,
    )  # fmt: skip
    path = write_events(tmp_path / name, events, "evt3" if name == "a.raw" else "evt2")
    assert len(read_events(path)) == n


def test_a_stream_cut_in_its_noise_fails_at_the_first_chunk(tmp_path):
    # A long file of noise is refused after its first chunk, not after decoding it all.
    from stella_bench.formats.raw import iter_raw

    _, chunks = iter_raw(noise_file(tmp_path, "3.0", n_bytes=400_000), chunk_bytes=4096)
    with pytest.raises(DataFileError, match="in its first 2,048 words"):
        next(chunks)
