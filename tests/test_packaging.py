"""The wheel installs the three top-level folders as stella_bench.generators/.metrics/.baselines."""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAPPED = {
    "stella_bench.generators": "generators",
    "stella_bench.metrics": "metrics",
    "stella_bench.baselines": "baselines",
}
PACKAGE_OF_FOLDER = {
    "stella_bench": "stella_bench",
    **{folder: package for package, folder in MAPPED.items()},
}


# What a wheel is built from: the project, without what running the suite writes into the tree
# (numba's caches appear and vanish under __pycache__ while other tests run beside this one).
_NOT_SOURCES = shutil.ignore_patterns(
    ".git",
    ".venv",
    "__pycache__",
    "build",
    "_build",
    "_generated",
    "*.egg-info",
    "ci-output",
    "demo-output",
    "abc-output",
)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    source = tmp_path_factory.mktemp("source") / "stella-bench"
    shutil.copytree(ROOT, source, ignore=_NOT_SOURCES)
    # No build isolation: the test extra installs setuptools, so this needs no network.
    built = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(out),
            str(source),
        ],
        capture_output=True,
        text=True,
    )
    assert built.returncode == 0, built.stderr[-3000:]  # pip's own words when the build fails
    (path,) = out.glob("stella_bench-*.whl")
    return path


@pytest.mark.slow
def test_wheel_holds_every_package_folder_and_no_generic_top_level_name(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert not top & {"generators", "metrics", "baselines", "tests", "benchmarks"}
    # Every subpackage on disk must be in the wheel (pyproject lists packages one by one).
    for folder, package in PACKAGE_OF_FOLDER.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            inner = init.relative_to(ROOT / folder).parent.parts
            assert "/".join((*package.split("."), *inner, "__init__.py")) in names, init
    assert any(n.endswith("entry_points.txt") for n in names)
    assert any(n.endswith("/LICENSE") for n in names)  # setuptools ships it in the dist-info


@pytest.mark.slow
def test_installed_wheel_imports_the_mapped_packages(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
        check=True,
        capture_output=True,
        text=True,
    )
    code = (
        "import importlib, sys; print('\\n'.join(importlib.import_module(m).__file__ for m in sys.argv[1:]))"
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    proc = subprocess.run(
        [sys.executable, "-c", code, "stella_bench", *MAPPED],
        cwd=tmp_path,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    files = proc.stdout.split()
    assert len(files) == 4
    for package, file in zip(["stella_bench", *MAPPED], files, strict=True):
        assert Path(file).is_relative_to(target), (package, file)
        assert Path(file).parent == target / package.replace(".", "/")


def test_license_and_citation_match_the_package():
    import yaml

    from stella_bench._version import __version__

    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert 'license = "MIT"' in (ROOT / "pyproject.toml").read_text()
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert citation["cff-version"] == "1.2.0" and citation["license"] == "MIT"
    assert citation["version"] == __version__  # bumped with the package
    (paper,) = citation["references"]
    assert paper["title"].startswith("STELLA: A modular framework")
    authors = [a["family-names"] for a in paper["authors"]]
    assert authors == ["Sachs", "Jung", "Kahl", "Willert", "Keuper", "Cierpka"]
    assert paper["identifiers"][0]["value"] == "10.21203/rs.3.rs-8886185/v1"


@pytest.mark.slow
def test_no_benchmark_script_shadows_a_module_its_libraries_import():
    """A script runs with benchmarks/ first on sys.path, so a benchmarks/coverage.py was what numba's
    optional `import coverage` loaded, and every benchmark using numba died on import."""
    benchmarks = Path(__file__).resolve().parents[1] / "benchmarks"
    libraries = "stella_bench, numba, numba.core.lowering, scipy.optimize, pandas, matplotlib.pyplot, h5py"
    code = f"import sys; sys.path.insert(0, {str(benchmarks)!r}); import {libraries}"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr.strip().splitlines()[-1]
