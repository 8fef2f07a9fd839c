"""The HTML leaderboard in a real browser: headless Chromium shows its table and both figures."""

from __future__ import annotations

import shutil
import subprocess

import cv2
import pytest

from stella_bench.grid.runner import plan_grid, resolve_names, run_grid
from stella_bench.reports.leaderboard import write_leaderboard

pytestmark = pytest.mark.slow
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def chromium(page, tmp_path, *args):
    command = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        f"--user-data-dir={tmp_path / 'profile'}",
        *args,
        page.as_uri(),
    ]
    return subprocess.run(command, capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (Debian: apt-get install chromium)")
def test_chromium_displays_the_table_and_the_figures(tiny_dataset, tmp_path):
    out = tmp_path / "r"
    plan = plan_grid(
        tiny_dataset,
        out,
        resolve_names("detector", ["dbscan", "image"], {}),
        resolve_names("tracker", ["kalman"], {}),
        split="all",
    )
    run_grid(plan, workers=2, progress=False)
    page = write_leaderboard(out, tmp_path / "lb", split="all", n_boot=50)["html"]
    dom = chromium(page, tmp_path, "--dump-dom").stdout
    assert dom.count("<tr class") + dom.count("<tr data-rank") == 2  # the two pairs
    assert '<td class="name">dbscan+kalman</td>' in dom and '<td class="name">image+kalman</td>' in dom
    assert dom.count('src="data:image/png;base64,') == 2
    shot = tmp_path / "shot.png"
    chromium(page, tmp_path, f"--screenshot={shot}", "--window-size=1400,1500", "--hide-scrollbars")
    image = cv2.imread(str(shot))
    assert image is not None and image.shape[:2] == (1500, 1400)
    # The figures' markers are the page's only saturated colours: the plots were drawn.
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    coloured = (hsv[..., 1] > 120) & (hsv[..., 2] > 80)
    assert coloured.sum() > 200
    # Text and table rules are dark on white: the page is not blank below the figures either.
    dark = image.mean(axis=2) < 100
    assert dark[: image.shape[0] // 2].sum() > 500 and dark[image.shape[0] // 2 :].sum() > 500


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (Debian: apt-get install chromium)")
def test_the_page_opens_on_its_table_and_sorts_it_from_the_address(tiny_dataset, tmp_path):
    out = tmp_path / "r"
    trackers = resolve_names("tracker", ["kalman", "kalman-rts", "spline"], {})
    plan = plan_grid(tiny_dataset, out, resolve_names("detector", ["dbscan"], {}), trackers, split="all")
    run_grid(plan, workers=2, progress=False)
    page = write_leaderboard(out, tmp_path / "lb", split="all", n_boot=50)["html"]
    dom = chromium(page, tmp_path, "--dump-dom").stdout
    assert dom.index('id="leaderboard"') < dom.index("<figure>")  # the table first, the figures below
    assert "position: sticky" in dom and 'class="board"' in dom

    def order(address_suffix: str) -> list[float]:
        command = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--dump-dom"]
        command += [f"--user-data-dir={tmp_path / 'profile'}", page.as_uri() + address_suffix]
        shown = subprocess.run(command, capture_output=True, text=True, timeout=120).stdout
        header = shown.split("<thead>")[1].split("</thead>")[0].split("<th")[1:]
        column = next(i for i, h in enumerate(header) if 'data-column="medae_xy"' in h)
        rows = shown.split("<tbody>")[1].split("</tbody>")[0].split("<tr")[1:]
        return [float(r.split("<td")[column + 1].split(">", 1)[1].split("<")[0]) for r in rows]

    up, down = order("#sort=medae_xy"), order("#sort=-medae_xy")
    assert len(up) == 3 and up == sorted(up) and down == sorted(up, reverse=True)
