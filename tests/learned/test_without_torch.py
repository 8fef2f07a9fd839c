"""Without torch the learned detectors are listed as unavailable, with the command that installs
the extra, and nothing else in the project needs torch. (Run in a subprocess where importing torch
fails, whether or not it is installed here.)"""

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow

BLOCK_TORCH = "import sys; sys.modules['torch'] = None; sys.modules['onnxruntime'] = None\n"


def run_python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", BLOCK_TORCH + code], capture_output=True, text=True, timeout=120
    )


def test_learned_detectors_are_listed_as_unavailable_with_the_install_command():
    out = run_python("from stella_bench.cli import main; main(['list', '--json'])")
    assert out.returncode == 0, out.stderr
    rows = {r["name"]: r for r in json.loads(out.stdout)["detectors"]}
    for name in ("heatmap", "recurrent"):
        assert "pip install 'stella-bench[ai]'" in rows[name]["unavailable"]
    assert "unavailable" not in rows["dbscan"]


def test_naming_one_fails_in_one_line_and_all_leaves_them_out(tmp_path):
    code = f"""
from stella_bench.cli import main
from stella_bench.generators.dataset_gen import generate_dataset
from stella_bench.grid.runner import resolve_names
small = {{"width_px": 64, "height_px": 48, "n_particles": 3, "n_particles_spread": 0, "duration_s": 0.02}}
generate_dataset("abc-ci", {str(tmp_path / "d")!r}, seed=1, n_sequences=1, overrides=small, progress=False)
print(sorted(s.name for s in resolve_names("detector", "all", {{}})))
print(main(["run", {str(tmp_path / "d")!r}, "--out", {str(tmp_path / "r")!r}, "--detectors", "heatmap",
    "--trackers", "kalman", "--split", "all"]))
"""
    out = run_python(code)
    assert out.returncode == 0, out.stderr
    names, status = out.stdout.strip().splitlines()[-2:]
    assert "heatmap" not in names and "recurrent" not in names and "dbscan" in names
    assert status == "2"
    error = out.stderr.strip().splitlines()[-1]
    assert error.startswith("stella-bench: error: detector 'heatmap' needs torch")
    assert "pip install 'stella-bench[ai]'" in error


def test_a_run_of_all_names_each_plugin_it_leaves_out_and_the_cpu_build_that_fixes_it(tmp_path):
    code = f"""
from stella_bench.cli import main
from stella_bench.generators.dataset_gen import generate_dataset
small = {{"width_px": 64, "height_px": 48, "n_particles": 3, "n_particles_spread": 0, "duration_s": 0.02}}
generate_dataset("abc-ci", {str(tmp_path / "d")!r}, seed=1, n_sequences=1, overrides=small, progress=False)
print(main(["run", {str(tmp_path / "d")!r}, "--out", {str(tmp_path / "r")!r}, "--detectors", "all",
    "--trackers", "kalman", "--pipelines", "none", "--split", "all"]))
"""
    out = run_python(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "0"
    lines = [line for line in out.stderr.splitlines() if " left out: " in line]
    assert sorted(line.split()[1] for line in lines) == ["heatmap", "recurrent"]
    for line in lines:
        assert line.startswith("detector ") and "needs torch" in line
        assert "--index-url https://download.pytorch.org/whl/cpu" in line  # not the CUDA build
