"""`stella-bench generate`: presets, determinism, resume, refusals, bad input."""

import numpy as np
import pandas as pd
import pytest
import stella_bench.generators.dataset_gen as dataset_gen
from scenes import SCATTER, SMALL_DISC
from stella_bench.generators import (
    PRESETS,
    GroundTruthParts,
    generate_dataset,
    generate_sequence,
    resolve_params,
)

from stella_bench import open_dataset, open_sequence, verify_dataset
from stella_bench.cli import main

TINY = {"width_px": 96, "height_px": 64, "n_particles": 8, "n_particles_spread": 2, "duration_s": 0.03}


def file_bytes(directory):
    return {p.name: p.read_bytes() for p in sorted(directory.glob("*.h5"))} | {
        "manifest.json": (directory / "manifest.json").read_bytes()
    }


def test_splits_of_the_paper_preset():
    splits = PRESETS["abc"].splits()
    assert (splits.count("train"), splits.count("val"), splits.count("test")) == (
        100,
        14,
        28,
    )  # 142 sequences
    assert PRESETS["abc-ci"].splits() == ["train", "val", "test"]


def test_a_few_sequences_still_give_a_test_sequence():
    # `generate abc --sequences 1` put its one sequence in train, so `run` (split test) found nothing.
    abc = PRESETS["abc"]
    assert abc.splits(1) == ["test"]
    assert abc.splits(2) == ["train", "test"]
    assert abc.splits(3) == ["train", "val", "test"]
    assert abc.splits(48).count("test") == 10 and abc.splits(48).count("val") == 5  # as before
    assert PRESETS["disc"].splits(2) == ["test", "test"]


@pytest.mark.parametrize("name", ["abc", "abc-analytic", "abc-ci", "abc-literal"])
def test_abc_presets_keep_eq_2_continuous_where_z_wraps(name):
    # The z term of eq. 2 is periodic in lambda_z; the domain in z is periodic in z_range. The
    # field is continuous across the wrap when z_range holds a whole number of wavelengths.
    from stella_bench.generators import resolve_params

    p = resolve_params(PRESETS[name].overrides)
    periods = p["z_range_px"] / p["lambda_z_px"]
    assert periods == pytest.approx(round(periods), abs=1e-9)
    # Within the draw: lambda_z +- spread moves the wrap by at most a hundredth of a period.
    assert p["z_range_px"] / (p["lambda_z_px"] - p["lambda_z_spread_px"]) - periods < 0.01


def test_abc_is_calibrated_and_abc_literal_keeps_the_printed_value():
    from stella_bench.generators import resolve_params

    assert resolve_params(PRESETS["abc"].overrides)["lambda_z_px"] == 12.0  # one period over z_range
    literal = resolve_params(PRESETS["abc-literal"].overrides)
    assert (literal["lambda_z_px"], literal["lambda_z_spread_px"]) == (0.3, 56e-6)


@pytest.mark.slow
def test_abc_literal_generates(tmp_path):
    manifest = generate_dataset("abc-literal", tmp_path / "lit", seed=0, overrides=TINY, progress=False)
    with open_dataset(manifest.parent).open(open_dataset(manifest.parent).sequences()[0]) as seq:
        assert seq.params["lambda_z_px"] == 0.3 and seq.n_events > 0


def test_abc_ci_data_set(tmp_path):
    manifest = generate_dataset("abc-ci", tmp_path / "ci", seed=3, progress=False)
    ds = open_dataset(manifest.parent)
    assert [e.split for e in ds] == ["train", "val", "test"] and verify_dataset(ds.path) == []
    with ds.open(ds.sequences("test")[0]) as seq:
        ev = seq.events()
        gt = seq.ground_truth()
        assert (seq.width, seq.height) == (256, 192) and len(ev) > 10_000
        assert seq.attrs["peak_velocity_px_s"] == 600.0 and seq.attrs["seed"] == 3
        # Stored by component, only the components used (format minor 1): no disc_* keys here.
        stored = seq.attrs["params"]
        assert set(stored) == {"common", "scene", "route", "sensor", "readout", "camera", "draws"}
        assert stored["route"] == {"name": "rendered", "params": {"frame_rate_hz": 1000.0}}
        assert stored["readout"] == {"name": "none", "params": {}}
        assert stored["scene"]["name"] == "abc" and "lambda_z_px" in stored["scene"]["params"]
        assert not any(k.startswith(("disc_", "readout_")) for k in seq.params)
        assert seq.params["route"] == "rendered" and seq.params["width_px"] == 256
        # Every pixel keeps the refractory period between its events.
        pix = ev.y.astype(np.int64) * seq.width + ev.x
        order = np.lexsort((ev.t, pix))
        same = pix[order][1:] == pix[order][:-1]
        assert np.diff(ev.t[order])[same].min() >= seq.params["refractory_us"] == 25.0
        assert gt["visible"].any() and gt["t"].max() == pytest.approx(0.25)


def test_each_data_set_names_the_generator_of_its_scene(tmp_path, capsys):
    # A small disc-ci (the disc's own generator), against abc-ci's.
    small = {k: v for k, v in SMALL_DISC.items() if k != "scene"} | {"duration_s": 0.01}
    disc = generate_dataset("disc-ci", tmp_path / "disc", seed=0, overrides=small, progress=False)
    abc = generate_dataset("abc-ci", tmp_path / "abc", seed=0, overrides=TINY, progress=False)
    assert open_dataset(disc.parent).manifest.generator == "stella-bench.disc"
    assert open_dataset(abc.parent).manifest.generator == "stella-bench.abc"
    assert main(["info", str(disc.parent)]) == 0
    assert "stella-bench.disc" in capsys.readouterr().out


@pytest.mark.slow
def test_same_seed_same_bytes_whatever_the_worker_count(tmp_path):
    one = generate_dataset("abc-ci", tmp_path / "w1", seed=1, overrides=TINY, progress=False).parent
    two = generate_dataset(
        "abc-ci", tmp_path / "w2", seed=1, overrides=TINY, workers=2, progress=False
    ).parent
    other = generate_dataset("abc-ci", tmp_path / "s2", seed=2, overrides=TINY, progress=False).parent
    assert file_bytes(one) == file_bytes(two)
    assert file_bytes(one)["seq_000.h5"] != file_bytes(other)["seq_000.h5"]


def test_fewer_sequences_are_the_first_ones_of_the_full_set(tmp_path):
    full = generate_dataset("abc-ci", tmp_path / "full", seed=4, overrides=TINY, progress=False).parent
    part = generate_dataset(
        "abc-ci", tmp_path / "part", seed=4, overrides=TINY, n_sequences=2, progress=False
    ).parent
    assert (part / "seq_000.h5").read_bytes() == (full / "seq_000.h5").read_bytes()
    assert not (part / "seq_002.h5").exists()


def test_a_killed_run_resumes_to_the_same_files(tmp_path, monkeypatch):
    reference = generate_dataset("abc-ci", tmp_path / "ref", seed=5, overrides=TINY, progress=False).parent
    made = []
    original = dataset_gen._make_sequence

    def dies_after_one(out, index, *args):
        if made:
            raise KeyboardInterrupt  # as if the process were killed while making the second
        made.append(index)
        return original(out, index, *args)

    monkeypatch.setattr(dataset_gen, "_make_sequence", dies_after_one)
    with pytest.raises(KeyboardInterrupt):
        generate_dataset("abc-ci", tmp_path / "run", seed=5, overrides=TINY, progress=False)
    run = tmp_path / "run"
    assert sorted(p.name for p in run.glob("*.h5")) == ["seq_000.h5"] and not (run / "manifest.json").exists()
    kept = (run / "seq_000.h5").stat().st_mtime_ns
    monkeypatch.setattr(dataset_gen, "_make_sequence", original)
    generate_dataset("abc-ci", run, seed=5, overrides=TINY, progress=False)
    assert (run / "seq_000.h5").stat().st_mtime_ns == kept  # finished work is kept, not redone
    assert file_bytes(run) == file_bytes(reference)


def test_a_folder_made_with_other_parameters_is_refused_unless_forced(tmp_path):
    out = generate_dataset("abc-ci", tmp_path / "ds", seed=0, overrides=TINY, progress=False).parent
    with pytest.raises(
        ValueError, match=r"made with other parameters \(differ: params, params\.threshold_on\)"
    ):
        generate_dataset("abc-ci", out, seed=0, overrides={**TINY, "threshold_on": 0.3}, progress=False)
    generate_dataset(
        "abc-ci", out, seed=0, overrides={**TINY, "threshold_on": 0.3}, force=True, progress=False
    )
    with open_sequence(out / "seq_000.h5") as seq:
        assert seq.params["threshold_on"] == 0.3


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["generate", "nope"],
            "unknown preset 'nope'; valid: abc, abc-literal, abc-scatter, abc-analytic, abc-ci",
        ),
        (["generate", "abc-ci", "--set", "speed=3"], "unknown parameter 'speed'; `stella-bench list` shows"),
        (["generate", "abc-ci", "--set", "threshold_on=0"], "threshold_on must be > 0 log; got 0.0"),
        (["generate", "abc-ci", "--set", "refractory_us=-5"], "refractory_us must be >= 0 us; got -5.0"),
        (["generate", "abc-ci", "--set", "n_particles=0"], "n_particles must be > 0 particles; got 0"),
        (
            ["generate", "abc-ci", "--set", "route=analytic", "--set", "max_substep_px=1"],
            "max_substep_px must be < 1 px",
        ),
        (
            ["generate", "abc-ci", "--set", "max_substep_px=0.2"],
            "max_substep_px is a parameter of route analytic, which this sequence does not use",
        ),
        (["generate", "disc-ci", "--set", "route=rendered"], "scene=disc needs route=analytic"),
        (["generate", "abc-ci", "--set", "route=magic"], "route must be one of analytic, rendered"),
        (["generate", "abc-ci", "--set", "lowpass=maybe"], "lowpass must be true or false"),
        (["generate", "abc-ci", "--set", "duration_s=inf"], "duration_s must be finite; got inf"),
        (["generate", "abc-ci", "--set", "amplitude_px_s=inf"], "amplitude_px_s must be finite"),
        (["generate", "abc-ci", "--set", "diameter_um=inf"], "diameter_um must be finite"),
        (["generate", "abc-ci", "--set", "gt_rate_hz=nan"], "gt_rate_hz must be finite"),
        (["generate", "abc-ci", "--set", "width_px=99999999999"], "width_px must lie within"),
        (["generate", "abc-ci", "--seed", "99999999999999999999999999"], "seed must be an integer in 0 .."),
        (["generate", "abc-ci", "--seed", "-1"], "seed must be an integer in 0 .."),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_out_naming_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    assert main(["generate", "abc-ci", "--out", str(tmp_path / "f")]) == 2
    assert "is a file; --out must name a folder" in capsys.readouterr().err


def test_command_line_generate_and_ideal_sensor(tmp_path, capsys):
    out = tmp_path / "cli"
    sets = [item for k, v in {**TINY, "sensor": "ideal"}.items() for item in ("--set", f"{k}={v}")]
    assert main(["generate", "abc-ci", "--out", str(out), "--sequences", "1", *sets]) == 0
    assert "manifest.json" in capsys.readouterr().out
    with open_sequence(out / "seq_000.h5") as seq:
        p = seq.params
        assert p["sensor"] == "dvs"  # the alias names the component it configures
        assert (p["noise"], p["mismatch"], p["lowpass"], p["refractory"]) == (False, False, False, False)
    # `info` names the components that made it.
    assert main(["info", str(out / "seq_000.h5")]) == 0
    assert "scene abc, route rendered, sensor dvs, readout none" in capsys.readouterr().out


# abc-scatter's illumination for abc: some instants that can fire leave no event there.
@pytest.mark.parametrize(("preset", "overrides"), [("abc-ci", {**TINY, **SCATTER}), ("disc-ci", "disc")])
def test_the_ground_truth_written_in_parts_is_the_sequences_whole_table(
    tmp_path, monkeypatch, preset, overrides
):
    # Parts of 500 rows (a few tracks each) for abc; the disc's scene makes its table whole.
    if overrides == "disc":
        overrides = {k: v for k, v in SMALL_DISC.items() if k != "scene"} | {"duration_s": 0.01}
    monkeypatch.setattr(dataset_gen, "TRUTH_ROWS_PER_PART", 500)
    out = generate_dataset(preset, tmp_path / "ds", seed=6, overrides=overrides, progress=False).parent
    params = resolve_params(PRESETS[preset].overrides, overrides)
    whole = generate_sequence(params, dataset_gen.sequence_seed(6, 0)).ground_truth
    parts = generate_sequence(params, dataset_gen.sequence_seed(6, 0), truth_rows_per_part=500).ground_truth
    assert isinstance(whole, pd.DataFrame) and isinstance(parts, GroundTruthParts)
    assert (len(list(parts)) > 2) == (preset == "abc-ci")
    pd.testing.assert_frame_equal(parts.to_frame(), whole, check_exact=True)
    pd.testing.assert_frame_equal(parts.to_frame(), whole, check_exact=True)  # iterated again, the same
    with open_sequence(out / "seq_000.h5") as seq:
        pd.testing.assert_frame_equal(seq.ground_truth(), whole, check_exact=True)
        visible = int(seq.ground_truth()["visible"].sum())
        assert visible > 0 and (visible < len(whole) or preset == "disc-ci")  # abc: the evidence counted
