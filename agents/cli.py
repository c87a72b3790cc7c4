"""Command-line plumbing shared by train.py and the leaderboard: one-line errors, checked integers.

A mistake on the command line is one line on stderr, ``<prog>: error: <what>``, naming the
option, the value and what is allowed, and exit status 2 (argparse's convention), before any
env or model exists.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import NoReturn

__all__ = ["ArgumentParser", "DefaultsHelpFormatter", "integer", "line_buffered_stdout", "positive_integer"]


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are one line (no usage block) with exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {' '.join(str(message).split())}\n")

    def fail(self, message: str) -> NoReturn:
        """A check after parsing failed: the same one line and exit status."""
        self.error(message)


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's help with each option's default, except where the default says nothing or
    misleads: none (``None``: the help says what happens), or a flag's (``--no-plots``'
    ``True`` would read as the plots being off)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        flag = action.nargs == 0 and not isinstance(action, argparse.BooleanOptionalAction)
        if action.default is None or flag:
            return action.help
        return super()._get_help_string(action)


def integer(allowed: str, ok: Callable[[int], bool]) -> Callable[[str], int]:
    """An argparse ``type``: an integer for which ``ok`` holds; otherwise the error says
    ``expected <allowed>, got <value>``."""

    def parse(text: str) -> int:
        """The integer ``text`` holds, if ``ok`` accepts it; else ``argparse.ArgumentTypeError``."""
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {text!r}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {value}")
        return value

    parse.__name__ = allowed  # argparse names the type in some messages
    return parse


#: The argparse ``type`` of a count: an integer >= 1.
positive_integer = integer("a positive integer", lambda n: n >= 1)


def line_buffered_stdout() -> None:
    """Each line printed reaches stdout as it is written, through a pipe (``| tee``) too, as on
    a terminal: a benchmark's rows as they are measured (where stdout can be reconfigured)."""
    if hasattr(sys.stdout, "reconfigure"):
        sys.stdout.reconfigure(line_buffering=True)
