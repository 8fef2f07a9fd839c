"""The one help formatter of every command: an option's default where it has one, once."""

from __future__ import annotations

import argparse

__all__ = ["DefaultsHelpFormatter"]


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Appends ``(default: X)`` to an option's help, unless there is nothing to show (None, False,
    an empty list) or the help already states its default. argparse's own
    ArgumentDefaultsHelpFormatter prints ``(default: None)`` for every option without one, and a
    second default after a help that names it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        nothing = default is None or default is False or default is argparse.SUPPRESS or default == []
        if not action.option_strings or nothing or "default" in text:
            return text
        return f"{text} (default: %(default)s)"
