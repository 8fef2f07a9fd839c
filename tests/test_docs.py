"""The README and the documentation: short, true to the committed board, their code runs, and the
generated reference pages list everything the code registers."""

import csv
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"


def _reference_module():
    spec = importlib.util.spec_from_file_location("stella_reference", DOCS / "_ext" / "stella_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _pages():
    hand_written = [p for p in DOCS.rglob("*.md") if not {"_build", "_generated"} & set(p.parts)]
    return [README, *hand_written]


def test_the_readme_is_short_and_cites_the_paper():
    text = README.read_text()
    assert len(text.splitlines()) <= 210
    for author in ("Sachs", "Jung", "Kahl", "Willert", "Keuper", "Cierpka"):
        assert author in text
    assert "10.21203/rs.3.rs-8886185/v1" in text
    assert "make demo" in text and ".venv/bin/stella-bench" in text


@pytest.mark.parametrize("page", _pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_issue_numbers_or_run_dates_in_the_pages(page):
    text = page.read_text()
    assert not re.search(r"\b[Ii]ssues? #?\d", text), "an issue number"
    assert not re.search(r"\b20\d\d-\d\d-\d\d\b", text), "a run's date (dated figures: benchmarks/results/)"


def _readme_board_rows():
    text = README.read_text()
    block = text[text.index("<!-- ci-board:start") : text.index("<!-- ci-board:end")]
    return [
        [c.strip() for c in line.strip("|").split("|")]
        for line in block.splitlines()[3:]  # the marker, the header and its rule
        if line.startswith("|")
    ]


def test_the_readme_board_is_the_committed_ci_board():
    with (ROOT / "leaderboards/ci/leaderboard.csv").open() as f:
        rows = list(csv.DictReader(f))
    best: dict[str, dict] = {}  # each detector's best row, and each pipeline's own
    for row in sorted(rows, key=lambda r: -float(r["hota"])):
        best.setdefault(row["detector"] or row["method"], row)
    shown = _readme_board_rows()
    assert [r[0] for r in shown] == [r["method"] for r in best.values()]  # in the board's order
    by_method = {r["method"]: r for r in best.values()}
    for method, text_input, *values in shown:
        row = by_method[method]
        assert text_input == row["input"]
        for text, column in zip(
            values, ("medae_xy", "medae_u_rel", "t_covered", "n_tracks_over_n_gt", "hota"), strict=True
        ):
            digits = len(text.split(".")[1])
            assert float(text) == pytest.approx(float(row[column]), abs=0.51 * 10**-digits), column


def test_the_readme_plugin_passes_the_conformance_kit(tmp_path, monkeypatch):
    text = README.read_text()
    code = re.search(r"<!-- plugin-example.*?```python\n(.*?)```", text, re.S).group(1)
    assert len(code.splitlines()) < 40
    (tmp_path / "mytracker.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    from mytracker import StepTracker
    from stella_example import WindowCentroid

    from stella_bench.grid.conformance import check_tracker

    check_tracker(StepTracker, WindowCentroid())


def test_the_cli_reference_lists_every_command():
    reference = _reference_module()
    page = reference.cli_page()
    commands = reference.subcommands()
    assert {"generate", "run", "score", "tune", "submit", "leaderboard", "demo"} <= set(commands)
    for name, parser in commands.items():
        assert f"## `{name}`" in page
        assert parser.format_usage().split()[1] in page


def test_the_registry_reference_lists_every_registered_component():
    from stella_bench.grid.registry import DETECTORS, METRICS, PIPELINES, PRESETS, TRACKERS

    page = _reference_module().registry_page()
    for registry in (PRESETS, DETECTORS, TRACKERS, PIPELINES, METRICS):
        names = [entry.name for entry in registry.entries()]
        assert names
        for name in names:
            assert f"### `{name}`" in page, name
    assert "sheet_sigma_px" in page  # a generator parameter


def test_every_committed_board_has_a_page():
    reference = _reference_module()
    folders = {
        p.parent.relative_to(ROOT / "leaderboards").as_posix()
        for p in ROOT.glob("leaderboards/**/leaderboard.md")
    }
    assert folders == {folder for _, folder, _, _ in reference.BOARDS}
    page = reference.board_page("ci", "CI", "the CI board")
    assert "{container} board" in page and "| recurrent+kalman-rts | chain |" in page
