"""The README's first Python example runs as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_first_python_example_runs(tmp_path, monkeypatch):
    block = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)
    assert namespace["window"].t.tolist() == [0]
    assert namespace["on"].t.tolist() == [0]
    assert namespace["gt"] is None


def test_quick_start_shows_the_two_commands():
    quick = README.read_text().split("## ")[1]
    assert "make demo" in quick and "make test" in quick
