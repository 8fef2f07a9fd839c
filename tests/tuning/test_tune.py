"""`stella-bench tune` end to end on the tiny data set: seeded and resumable (also after SIGKILL),
shared by two processes, failing trials recorded, the test split never read, bad input one line."""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest

from stella_bench.cli.app import main
from stella_bench.tuning.study import tune

PAIR = {"detector": "dbscan", "tracker": "kalman"}
RUN = {"workers": 1, "timeout_s": 300.0}


def load(out: Path, name: str = "dbscan+kalman") -> optuna.Study:
    """The study, read while a tune process may be writing it: under its ask lock, as tune opens
    the storage (two processes creating a new SQLite file's tables at once collide)."""
    with open(out / "study.db.lock", "a+") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        storage = optuna.storages.RDBStorage(
            f"sqlite:///{out / 'study.db'}", engine_kwargs={"connect_args": {"timeout": 60}}
        )
        return optuna.load_study(study_name=name, storage=storage)


def trials_of(out: Path, name: str = "dbscan+kalman") -> list[tuple]:
    """(state, params, values) of the study's trials that count (not the stale ones), in order."""
    study = load(out, name)
    stale = set(study.user_attrs.get("stella_bench_stale_trials", []))
    return [
        (t.state.name, t.params, t.values) for t in study.get_trials(deepcopy=False) if t.number not in stale
    ]


@pytest.fixture(scope="module")
def four_trials(tiny_dataset, tmp_path_factory):
    """An uninterrupted study of four trials (seed 5), the reference of the tests below."""
    out = tmp_path_factory.mktemp("tune") / "ref"
    tune(tiny_dataset, out, **PAIR, trials=4, seed=5, run_options=RUN, progress=False)
    return out


@pytest.mark.slow
def test_a_study_is_seeded_and_a_rerun_adds_only_the_missing_trials(tiny_dataset, four_trials, tmp_path):
    out = tmp_path / "b"
    tune(tiny_dataset, out, **PAIR, trials=2, seed=5, run_options=RUN, progress=False)
    reference = trials_of(four_trials)
    assert [t[0] for t in reference] == ["COMPLETE"] * 4
    assert (
        reference[0][1]["detector.eps_px"] == 4.0 and reference[0][1]["tracker.q_velocity"] == 1e3
    )  # defaults
    assert reference[1][1]["detector.eps_px"] != 4.0  # then the sampler's
    assert trials_of(out) == reference[:2]
    result = tune(tiny_dataset, out, **PAIR, trials=4, seed=5, run_options=RUN, progress=False)
    assert trials_of(out) == reference  # the resumed study goes on where the first run stopped
    assert result.n_complete == 4
    # A scored trial's results are deleted (a full-size one stores ~150 MB a sequence) unless kept.
    assert not list((out / "results-0").glob("cells/*/*")) and not list(
        (out / "results-0").glob("detections/*/*")
    )
    other = tune(
        tiny_dataset,
        tmp_path / "c",
        **PAIR,
        trials=2,
        seed=6,
        run_options=RUN,
        keep_results=True,
        progress=False,
    )
    assert trials_of(tmp_path / "c")[1][1] != reference[1][1]  # another seed, other parameters
    assert other.n_complete == 2
    assert len(list((tmp_path / "c" / "results-0").glob("cells/*/*"))) == 2


@pytest.mark.slow
def test_the_params_file_holds_the_best_trial_and_runs_as_a_tuned_row(
    tiny_dataset, four_trials, tmp_path, capsys
):
    params = json.loads((four_trials / "params.json").read_text())
    reference = trials_of(four_trials)
    best = max(range(4), key=lambda i: reference[i][2][0])
    assert params["tuning"]["trial"] == best and params["tuning"]["n_trials"] == 4
    assert params["tuning"]["split"] == "val" and params["val_scores"]["hota"] == pytest.approx(
        reference[best][2][0]
    )
    assert params["detector"]["params"]["eps_px"] == reference[best][1]["detector.eps_px"]
    # The tracker's output interval follows the detector's tuned window.
    assert params["tracker"]["params"]["dt_s"] == params["detector"]["params"]["dt_s"]
    results, board = tmp_path / "results", tmp_path / "board"
    argv = ["run", str(tiny_dataset), "--out", str(results), "--split", "val", "--workers", "1"]
    argv += ["--detectors", "dbscan", "--trackers", "kalman", "--pipelines", "none"]
    assert main([*argv, "--params", str(four_trials / "params.json")]) == 0
    assert "tuned on split 'val' of this data set: its scores there are optimistic" in capsys.readouterr().err
    assert main(["leaderboard", str(results), "--out", str(board), "--split", "val", "--n-boot", "10"]) == 0
    import pandas as pd

    table = pd.read_csv(board / "leaderboard.csv", keep_default_na=False).set_index("detector")
    assert table.loc["dbscan[tuned]", "tuning"] == "tuned (val, 4 trials)"
    assert table.loc["dbscan", "tuning"] == ""
    # Run on the tuning split itself, the tuned row scores what its trial scored.
    assert table.loc["dbscan[tuned]", "hota"] == pytest.approx(reference[best][2][0])
    assert "| dbscan[tuned]+kalman[tuned] | tuned (val, 4 trials) |" in (board / "leaderboard.md").read_text()


@pytest.mark.slow
def test_score_takes_a_params_file(tiny_dataset, four_trials, tmp_path, capsys):
    params = str(four_trials / "params.json")
    argv = ["score", str(tiny_dataset), "--params", params, "--baseline", "dbscan+kalman", "--split", "all"]
    argv += ["--out", str(tmp_path / "r"), "--workers", "1", "--n-boot", "10", "--json"]
    assert main(argv) == 0
    comparison = json.loads(capsys.readouterr().out)
    assert comparison["new"]["method"] == "dbscan[tuned]+kalman[tuned]"
    assert comparison["baseline"]["method"] == "dbscan+kalman"
    assert main([*argv, "--detector", "dbscan"]) == 2
    assert "give it without --detector and --tracker" in capsys.readouterr().err


def _tune_command(dataset, out, trials: int, *extra: str) -> list[str]:
    pair = ["--detector", "dbscan", "--tracker", "kalman"]
    counts = ["--trials", str(trials), "--seed", "5", "--workers", "1"]
    return [
        sys.executable,
        "-m",
        "stella_bench",
        "tune",
        str(dataset),
        *pair,
        *counts,
        "--out",
        str(out),
        *extra,
    ]


@pytest.mark.slow
def test_a_trial_killed_while_it_was_being_asked_is_drawn_again_whole(tiny_dataset, four_trials, tmp_path):
    # SIGKILL can land while `ask` writes a new trial's parameters one by one: a RUNNING trial with
    # no owner and only some of them. Running those again, the rest drawn anew, changed the study
    # (seen under load in CI); the trial must be drawn again whole, at the same count.
    out = tmp_path / "mid-ask"
    tune(tiny_dataset, out, **PAIR, trials=1, seed=5, run_options=RUN, progress=False)
    study = load(out)
    half = study.ask()
    half.suggest_float("detector.eps_px", 2.0, 8.0)  # one of its parameters, then the kill
    tune(tiny_dataset, out, **PAIR, trials=4, seed=5, run_options=RUN, progress=False)
    assert trials_of(out) == trials_of(four_trials)
    assert load(out).user_attrs["stella_bench_stale_trials"] == [half.number]


@pytest.mark.slow
def test_a_study_killed_with_sigkill_resumes_to_the_same_trials(tiny_dataset, four_trials, tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        _tune_command(tiny_dataset, out, 4),
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline:  # kill it while a trial after the first runs
            time.sleep(0.2)
            states = [t[0] for t in trials_of(out)] if _has_study(out) else []
            if states[:1] == ["COMPLETE"] and "RUNNING" in states[1:3]:
                break
        else:
            pytest.fail("the tune process never reached its second trial")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    killed = [i for i, t in enumerate(trials_of(out)) if t[0] == "RUNNING"]
    assert len(killed) == 1 and killed[0] in (1, 2)
    tune(tiny_dataset, out, **PAIR, trials=4, seed=5, run_options=RUN, progress=False)
    assert trials_of(out) == trials_of(four_trials)
    assert load(out).user_attrs["stella_bench_stale_trials"] == killed  # the killed trial, run again
    assert (
        json.loads((out / "params.json").read_text())["detector"]
        == json.loads((four_trials / "params.json").read_text())["detector"]
    )


def _has_study(out: Path) -> bool:
    if not (out / "study.db").is_file():
        return False
    try:
        load(out)
        return True
    except KeyError:  # the process is still creating it
        return False


@pytest.mark.slow
def test_two_processes_on_one_storage_share_the_trials_without_duplicates(tiny_dataset, tmp_path):
    out = tmp_path / "shared"
    procs = [
        subprocess.Popen(
            _tune_command(tiny_dataset, out, 6), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        for _ in range(2)
    ]
    errors = [p.communicate(timeout=300)[1].decode() for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [e[-2000:] for e in errors]
    trials = trials_of(out)
    assert [t[0] for t in trials] == ["COMPLETE"] * 6
    assert len({json.dumps(t[1], sort_keys=True) for t in trials}) == 6  # no parameter set twice
    study = load(out)
    slots = {t.user_attrs["owner"]["slot"] for t in study.get_trials(deepcopy=False)}
    assert slots == {0, 1}  # both processes ran trials, each in its own results folder
    assert (out / "results-0").is_dir() and (out / "results-1").is_dir()


BROKEN = '''
from dataclasses import dataclass

from stella_bench import Detector, param
from stella_bench.grid.plugins import Range


@dataclass(frozen=True)
class Params:
    radius_px: float = param(3.0, "px", "a radius", search=Range(1.0, 5.0))


class Breaks(Detector):
    """Fails on every sequence."""

    name = "breaks"
    description = "always fails"
    Params = Params

    def _detect(self, events):
        raise RuntimeError(f"cannot detect at radius {self.params.radius_px:.2f} px")
'''


@pytest.mark.slow
def test_failing_trials_are_recorded_and_a_third_party_range_is_tuned(
    tiny_dataset, tmp_path, monkeypatch, capsys
):
    (tmp_path / "mine.py").write_text(BROKEN)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    space = tmp_path / "space.json"
    space.write_text(json.dumps({"tracker": {k: None for k in _kalman_ranges()}}))
    argv = ["tune", str(tiny_dataset), "--detector", "mine:Breaks", "--tracker", "kalman", "--trials", "2"]
    assert main([*argv, "--workers", "1", "--out", str(tmp_path / "t"), "--space", str(space)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("stella-bench: error: no trial of study 'mine:Breaks+kalman' scored")
    study = load(tmp_path / "t", "mine:Breaks+kalman")
    trials = study.get_trials()
    assert [t.state.name for t in trials] == ["FAIL", "FAIL"]
    assert all("cannot detect at radius" in t.user_attrs["error"] for t in trials)
    assert [set(t.params) for t in trials] == [{"detector.radius_px"}] * 2  # only the plugin's own range


def _kalman_ranges() -> list[str]:
    from stella_bench.grid.registry import TRACKERS
    from stella_bench.grid.search_space import declared_space

    return list(declared_space(TRACKERS.get("kalman").Params))


@pytest.mark.slow
def test_the_test_split_is_never_read(tiny_dataset, tmp_path):
    data = tmp_path / "data"
    shutil.copytree(tiny_dataset, data)
    manifest = json.loads((data / "manifest.json").read_text())
    for entry in manifest["sequences"]:
        if entry["split"] == "test":
            (data / entry["file"]).write_bytes(b"")  # no longer readable as a sequence
            (data / entry["file"]).chmod(0)
    objectives = "medae_xy,t_covered"  # several: a Pareto front
    result = tune(
        data, tmp_path / "t", **PAIR, trials=2, objectives=objectives, run_options=RUN, progress=False
    )
    assert result.n_complete == 2
    front = json.loads((tmp_path / "t" / "pareto" / "front.json").read_text())
    assert [o["metric"] for o in front["objectives"]] == ["medae_xy", "t_covered"]
    assert all((tmp_path / "t" / "pareto" / f["file"]).is_file() for f in front["front"])
    with pytest.raises(ValueError, match="split must be one of"):
        tune(data, tmp_path / "u", **PAIR, trials=1, split="test", progress=False)


@pytest.mark.parametrize(
    ("extra", "space", "says"),
    [
        ([], {"detector": {"eps_px": {"low": 8, "high": 2}}}, "detector.eps_px: low must be below high"),
        ([], {"detector": {"eps": {"low": 2, "high": 8}}}, "detector 'dbscan' has no parameter 'eps'"),
        (["--objective", "hotta"], None, "--objective: 'hotta' is not a registered metric"),
        (["--split", "test"], None, "invalid choice: 'test'"),
        (["--set", "tracker.kalman-rts.beta=1"], None, "'kalman-rts' is not the tracker being tuned"),
        # A choice or a bound the parameter cannot take fails before the first trial, not in every one.
        ([], {"detector": {"min_samples": {"choices": [3, 0]}}}, "--space: detector.min_samples = 0: "),
        ([], {"detector": {"eps_px": {"low": -2, "high": 8}}}, "--space: detector.eps_px = -2: "),
        ([], {"tracker": {"q_velocity": {"choices": ["fast"]}}}, "--space: tracker.q_velocity = 'fast': "),
        (["--storage", "foo://bar"], None, "--storage 'foo://bar': cannot open it: "),
        (["--filters", "uod,uod"], None, "--filters: uod given twice"),
        ([], {"filter": {"uod": {"threshold": {"low": 1, "high": 3}}}}, "--space: filter.uod is not a stage"),
        (
            ["--filters", "track-quality"],
            {"filter": {"track-quality": {"min_samples": {"low": 0, "high": 5}}}},
            "--space: filter.track-quality.min_samples = 0: ",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tiny_dataset, tmp_path, capsys, extra, space, says):
    argv = [
        "tune",
        str(tiny_dataset),
        "--detector",
        "dbscan",
        "--tracker",
        "kalman",
        "--out",
        str(tmp_path / "t"),
    ]
    if space is not None:
        (tmp_path / "space.json").write_text(json.dumps(space))
        extra = [*extra, "--space", str(tmp_path / "space.json")]
    with pytest.raises(SystemExit) if "invalid choice" in says else _returns(2) as status:
        status.value = main([*argv, *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert says in err[-1]
    if "invalid choice" not in says:
        assert len(err) == 1 and err[0].startswith("stella-bench: error: ")
        assert not (tmp_path / "t" / "study.db").exists()  # refused before any trial


class _returns:
    def __init__(self, code: int) -> None:
        self.code, self.value = code, None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> bool:
        assert self.value == self.code, f"exit status {self.value}, expected {self.code}"
        return False


def test_a_study_set_up_otherwise_is_refused(tiny_dataset, four_trials, tmp_path):
    out = tmp_path / "again"
    shutil.copytree(four_trials, out, ignore=shutil.ignore_patterns("results-*", ".slots"))
    with pytest.raises(ValueError, match="was set up with another objectives"):
        tune(tiny_dataset, out, **PAIR, trials=5, seed=5, objectives="medae_xy", progress=False)


@pytest.mark.parametrize("name", ["random.db", "random.log"])
def test_a_storage_file_of_random_bytes_is_one_line(tiny_dataset, tmp_path, capsys, name):
    storage = tmp_path / name
    storage.write_bytes(bytes(range(256)) * 16)
    url = f"sqlite:///{storage}" if name.endswith(".db") else str(storage)
    argv = ["tune", str(tiny_dataset), "--detector", "dbscan", "--tracker", "kalman", "--trials", "1"]
    assert main([*argv, "--out", str(tmp_path / "t"), "--storage", url]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"stella-bench: error: --storage {url!r}: cannot open it: ")


@pytest.mark.slow
def test_a_chain_with_a_filter_is_tuned_and_runs_as_its_tuned_row(tiny_dataset, tmp_path, capsys):
    # The pair held at its defaults: the study searches the filter's ranges alone.
    space = tmp_path / "space.json"
    held = {
        "detector": {k: None for k in _declared("detector", "dbscan")},
        "tracker": {k: None for k in _kalman_ranges()},
    }
    space.write_text(json.dumps(held))
    out = tmp_path / "t"
    argv = [
        "tune",
        str(tiny_dataset),
        *_pair_args(),
        "--filters",
        "track-quality",
        "--trials",
        "2",
        "--seed",
        "5",
    ]
    assert main([*argv, "--workers", "1", "--out", str(out), "--space", str(space)]) == 0
    trials = trials_of(out, "dbscan+kalman+track-quality")
    keys = {"filter.track-quality." + k for k in _declared("filter", "track-quality")}
    assert [set(t[1]) for t in trials] == [keys] * 2
    assert trials[0][1]["filter.track-quality.min_samples"] == 3  # the defaults first
    params = json.loads((out / "params.json").read_text())
    assert params["format_version"] == 2 and params["detector"]["params"] == {}
    assert [f["name"] for f in params["filters"]] == ["track-quality"]
    best = max(trials, key=lambda t: t[2][0])
    assert params["filters"][0]["params"]["min_samples"] == best[1]["filter.track-quality.min_samples"]
    results, board = tmp_path / "results", tmp_path / "board"
    run = ["run", str(tiny_dataset), "--out", str(results), "--split", "val", "--workers", "1"]
    run += [
        "--detectors",
        "none",
        "--trackers",
        "none",
        "--pipelines",
        "none",
        "--params",
        str(out / "params.json"),
    ]
    assert main(run) == 0
    assert main(["leaderboard", str(results), "--out", str(board), "--split", "val", "--n-boot", "10"]) == 0
    import pandas as pd

    row = pd.read_csv(board / "leaderboard.csv", keep_default_na=False).iloc[0]
    assert (row["method"], row["detector"], row["filters"]) == (
        "dbscan+kalman+track-quality[tuned]",
        "dbscan",
        "track-quality[tuned]",
    )
    assert row["hota"] == pytest.approx(best[2][0])  # on its tuning split: what its trial scored
    score = ["score", str(tiny_dataset), "--params", str(out / "params.json"), "--baseline", "dbscan+kalman"]
    capsys.readouterr()
    assert main([*score, "--split", "val", "--out", str(results), "--workers", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["new"]["method"] == "dbscan+kalman+track-quality[tuned]"
    assert main([*score, "--filters", "uod", "--split", "val", "--out", str(results)]) == 2
    assert "names its filters itself" in capsys.readouterr().err


def _pair_args() -> list[str]:
    return ["--detector", PAIR["detector"], "--tracker", PAIR["tracker"]]


def _declared(kind: str, name: str) -> list[str]:
    from stella_bench.grid.registry import PLUGIN_REGISTRIES
    from stella_bench.grid.search_space import declared_space

    return list(declared_space(PLUGIN_REGISTRIES[kind].get(name).Params))
