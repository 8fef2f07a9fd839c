import dataclasses
import json
import subprocess
import sys

import h5py
import numpy as np
import pytest
from builders import DURATION_S

from stella_bench import __version__
from stella_bench.cli import main


def run(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"stella-bench {__version__}"


def test_list_shows_every_registry(capsys):
    status, out, _ = run(capsys, "list")
    assert status == 0
    for section in ("presets", "detectors", "trackers", "filters", "pipelines", "metrics"):
        assert section in out
    assert "generator parameters" in out and "threshold_on" in out
    assert "[reads: camera]" in out  # a pipeline says what it reads
    status, out, _ = run(capsys, "list", "--json")
    listing = json.loads(out)
    assert set(listing) == {
        "presets",
        "detectors",
        "trackers",
        "filters",
        "pipelines",
        "metrics",
        "generator_parameters",
    }
    trackpy = next(p for p in listing["pipelines"] if p["name"] == "trackpy")
    assert trackpy["inputs"] == ["camera"] and "max_speed_px_s" in {p["name"] for p in trackpy["parameters"]}
    assert {"abc", "abc-ci", "abc-analytic"} <= {p["name"] for p in listing["presets"]}
    units = {p["name"]: p["unit"] for p in listing["generator_parameters"]}
    assert units["refractory_us"] == "us" and units["amplitude_px_s"] == "px/s"
    # Grouped by the component that reads them; each parameter is declared once.
    owner = {p["name"]: p["group"] for p in listing["generator_parameters"]}
    assert len(owner) == len(listing["generator_parameters"])
    assert owner["disc_rate_hz"] == "scene disc" and owner["lambda_z_px"] == "scene abc"
    assert owner["frame_rate_hz"] == "route rendered" and owner["threshold_on"] == "sensor dvs"
    assert owner["readout_rate_eps"] == "readout arbiter" and owner["width_px"] == "sequence"


def test_info_on_a_sequence(capsys, sequence_path, events, ground_truth):
    status, out, _ = run(capsys, "info", str(sequence_path))
    assert status == 0
    assert "64 x 48 px" in out and f"{len(events):,} (ON {events.n_on:,}" in out
    status, out, _ = run(capsys, "info", str(sequence_path), "--json")
    info = json.loads(out)
    assert info["kind"] == "sequence" and info["n_events"] == len(events)
    assert info["event_rate_hz"] == pytest.approx(len(events) / DURATION_S)
    assert info["n_gt_tracks"] == ground_truth["track_id"].nunique()
    assert info["n_gt_visible_samples"] == int(ground_truth["visible"].sum())
    assert info["n_frames"] == 4 and info["split"] == "test"


def test_info_on_a_data_set(capsys, dataset_dir):
    status, out, _ = run(capsys, "info", str(dataset_dir))
    assert status == 0 and "train 1, val 1, test 1" in out and "seq_002" in out
    status, out, _ = run(capsys, "info", str(dataset_dir / "manifest.json"), "--json")
    info = json.loads(out)
    assert info["kind"] == "dataset" and info["n_sequences"] == 3
    assert info["n_events"] == sum(s["n_events"] for s in info["sequences"]) == 3 * 2000


def test_verify_ok_and_changed(capsys, dataset_dir):
    status, out, _ = run(capsys, "verify", str(dataset_dir))
    assert status == 0 and out.startswith("ok")
    path = dataset_dir / "seq_000.h5"
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))
    (dataset_dir / "seq_002.h5").unlink()
    status, out, err = run(capsys, "verify", str(dataset_dir))
    assert status == 1
    assert "changed: seq_000.h5" in out and "missing: seq_002.h5" in out and "seq_001" not in out
    assert "2 problem(s)" in err


def _bad_files(tmp_path, sequence_path):
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5")
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(sequence_path.read_bytes()[:2000])
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = np.arange(3)
    return {
        "missing": (tmp_path / "absent.h5", "no such file or folder"),
        "not hdf5": (text, "not an HDF5 file"),
        "truncated": (truncated, "truncated HDF5 file"),
        "no events": (other, "no /events group"),
    }


def test_bad_files_give_one_line_and_exit_2(capsys, tmp_path, sequence_path):
    for path, problem in _bad_files(tmp_path, sequence_path).values():
        status, out, err = run(capsys, "info", str(path))
        assert status == 2, path
        assert out == ""
        assert err.count("\n") == 1 and str(path) in err and problem in err and "Traceback" not in err


def test_verify_of_a_bad_data_set_exits_2(capsys, tmp_path):
    status, _, err = run(capsys, "verify", str(tmp_path))
    assert status == 2 and "no manifest.json" in err and err.count("\n") == 1


@pytest.mark.slow
def test_console_entry_has_no_traceback_and_exit_2(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "stella_bench", "info", str(tmp_path / "x.h5")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"stella-bench: error: {tmp_path / 'x.h5'}: no such file or folder"


def test_bad_arguments_exit_2(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["info"])
    assert exit_info.value.code == 2


@pytest.mark.slow
def test_a_closed_stdout_ends_quietly():
    # `stella-bench list | head -1`: the reader is gone before the listing is printed.
    proc = subprocess.Popen(
        [sys.executable, "-m", "stella_bench", "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.stderr.close()
    proc.wait(timeout=60)
    assert err == "" and proc.returncode == 141


def test_help_shows_each_default_once_and_none_that_is_not_there():
    import argparse

    from stella_bench.cli import build_parser

    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    for name, parser in sub.choices.items():
        text = parser.format_help()
        assert "(default: None)" not in text and "(default: False)" not in text, name
    score = sub.choices["score"].format_help()
    assert "(default: 1000)" in score  # a real default is shown
    assert score.count("stella-results/") == 1  # the help that names its default gets no second one


def test_verify_checks_every_sequences_events_and_info_names_it(capsys, dataset_dir):
    # A sequence unsorted in t when the manifest was written (its sha256 matches): `run` refuses
    # it. `info DATASET` summarises without reading every event, and says that `verify` is the
    # check; `verify` reads every event as the single-file `info` does.
    import h5py

    from stella_bench.data.dataset import read_manifest, sequence_entry, write_manifest

    path = dataset_dir / "seq_001.h5"
    with h5py.File(path, "r+") as f:
        f["events/t"][...] = f["events/t"][...][::-1]
    manifest = read_manifest(dataset_dir)
    entries = tuple(
        sequence_entry(dataset_dir, e.file, e.split) if e.file == path.name else e for e in manifest.sequences
    )
    write_manifest(dataset_dir, dataclasses.replace(manifest, sequences=entries))
    status, out, _ = run(capsys, "info", str(dataset_dir))
    assert status == 0 and f"stella-bench verify {dataset_dir}" in out
    status, out, err = run(capsys, "verify", str(dataset_dir))
    assert status == 1
    assert "invalid: seq_001.h5" in out and "not sorted by t" in out and "1 problem(s)" in err
