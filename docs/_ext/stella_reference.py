"""Writes the documentation's generated pages before Sphinx reads the sources.

The command-line reference comes from the argparse parser, the registry reference from the
registries (what ``stella-bench list`` prints), and each committed leaderboard's page from its
``leaderboard.md``; all under ``docs/_generated/`` (not committed), rewritten at every build, so
the site cannot drift from the code or the boards. The functions return text, so the tests check
them without Sphinx.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1]
ROOT = DOCS.parent
GENERATED = DOCS / "_generated"

#: The committed boards, as (page name, folder under leaderboards/, title, what it holds).
BOARDS = (
    ("ci", "ci", "CI board: abc-ci", "rebuilt by every CI run; its metrics must equal the committed CSV"),
    ("abc", "abc", "abc: the full-size board", "the test split (28 sequences) of the whole abc preset"),
    ("abc-tuned", "abc/tuned", "abc: tuned pairs", "tuned configurations beside their defaults"),
    ("abc-pareto", "abc/tuned/pareto", "abc: a Pareto front", "members of a four-score study's front"),
    ("disc", "disc", "disc: the rotating disc", "the whole disc preset, every rate, all test"),
)


def _subparsers(parser):
    import argparse

    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))


def subcommands() -> dict[str, object]:
    """Each ``stella-bench`` subcommand's parser, by name, in the parser's order."""
    from stella_bench.cli.app import build_parser

    return dict(_subparsers(build_parser()).choices.items())


def cli_page() -> str:
    """The command-line reference: every subcommand's help as ``--help`` prints it."""
    from stella_bench.cli.app import build_parser

    os.environ["COLUMNS"] = "100"  # the same wrapping on every machine
    parser = build_parser()
    action = _subparsers(parser)
    helps = {choice.dest: choice.help for choice in action._choices_actions}
    parts = [
        "# Command line\n",
        "Every command of `stella-bench`, as `stella-bench COMMAND --help` prints it. "
        "Bad input ends with one line naming the file or parameter and exit status 2.\n",
        "```text\n" + parser.format_help() + "```\n",
    ]
    for name, sub in action.choices.items():
        parts.append(f"## `{name}`\n\n{helps.get(name, '')}\n\n```text\n{sub.format_help()}```\n")
    return "\n".join(parts)


def _md_cell(text: object) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def registry_page() -> str:
    """The registry reference: every registered preset, detector, tracker, pipeline and metric
    with its description and parameters, and every generator parameter with its unit."""
    from stella_bench.cli.app import registered

    listing = registered()
    parts = [
        "# Registered components\n",
        "What this installation registers (`stella-bench list` prints the same). "
        "A plugin package adds its own through entry points; see the plugin guide.\n",
    ]
    for plural, rows in listing.items():
        if plural == "generator_parameters":
            continue
        parts.append(f"## {plural.capitalize()} ({len(rows)})\n")
        for row in rows:
            parts.append(f"### `{row['name']}`\n\n{_md_cell(row['description'])}\n")
            if row.get("details"):
                parts.append(f"{_md_cell(row['details'])}\n")
            if row.get("parameters"):
                parts.append("| parameter | default | unit | meaning | tuning range |\n|---|---|---|---|---|")
                for p in row["parameters"]:
                    cells = (
                        p["name"],
                        p["default"],
                        p["unit"] or "-",
                        p["description"],
                        p.get("range") or "-",
                    )
                    parts.append("| " + " | ".join(_md_cell(c) for c in cells) + " |")
                parts.append("")
    params = listing["generator_parameters"]
    parts.append(f"## Generator parameters ({len(params)})\n")
    parts.append(
        "Set with `stella-bench generate PRESET --set key=value`; components are chosen with "
        "`--set scene=|route=|sensor=|readout=NAME`.\n"
    )
    parts.append("| parameter | component | default | unit | meaning |\n|---|---|---|---|---|")
    for p in params:
        cells = (p["name"], p["group"], p["default"], p["unit"] or "-", p["description"])
        parts.append("| " + " | ".join(_md_cell(c) for c in cells) + " |")
    return "\n".join(parts) + "\n"


def board_page(folder: str, title: str, about: str) -> str:
    """One committed leaderboard as a page: its Markdown table (sortable on the site: click a
    header) and its figures."""
    board = ROOT / "leaderboards" / folder
    body = (board / "leaderboard.md").read_text(encoding="utf-8")
    body = re.sub(r"\A# .*\n", "", body)  # the page has its own title
    body = re.sub(r"^#+ ", "### ", body, flags=re.M)  # its sections below the page's
    depth = "../../../"  # from docs/_generated/boards/ to the repository's root
    figures = "".join(
        f"\n![{name} of this board]({depth}leaderboards/{folder}/{name}.png)\n"
        for name in ("fig7a", "fig7b")
        if (board / f"{name}.png").exists()
    )
    return (
        f"# {title}\n\n{about[:1].upper()}{about[1:]} (`leaderboards/{folder}/`). Click a column's header to "
        f"sort by it.\n\n:::{{container}} board\n{body}\n:::\n{figures}"
    )


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:  # unchanged: no rebuild
        path.write_text(text, encoding="utf-8")


def write_pages(_app=None, _config=None) -> None:
    from stella_bench.reports.html import SORT_SCRIPT

    _write(GENERATED / "static" / "sortable.js", SORT_SCRIPT)  # the HTML board's own sorting
    _write(GENERATED / "cli.md", cli_page())
    _write(GENERATED / "registry.md", registry_page())
    for page, folder, title, about in BOARDS:
        _write(GENERATED / "boards" / f"{page}.md", board_page(folder, title, about))


def setup(app):
    app.connect("config-inited", write_pages)  # before the builder checks html_static_path
    return {"parallel_read_safe": True, "parallel_write_safe": True}
