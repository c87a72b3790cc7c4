"""Command-line plumbing shared by train.py and the leaderboard: one-line errors, checked integers.

A mistake on the command line is one line on stderr, ``<prog>: error: <what>``, naming the
option, the value and what is allowed, and exit status 2 (argparse's convention), before any
env or model exists.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

# the package's commands (calibrate, analysis) share it
from maglev_gym.checks import ArgumentParser

__all__ = ["ArgumentParser", "DefaultsHelpFormatter", "integer", "line_buffered_stdout", "positive_integer", "thread_count"]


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


def thread_count(default: str | None = None) -> Callable[[str], int]:
    """An argparse ``type``: torch's CPU threads, an integer in ``[1, os.cpu_count()]`` (or -1,
    described by ``default``, where given). More threads than the machine's CPUs only wait for
    one another, and far more crash torch's thread pool (a segmentation fault at 100000)."""
    cpus = os.cpu_count() or 1
    allowed = f"an integer in [1, {cpus}] (this machine's CPUs)"
    if default is not None:
        return integer(f"-1 ({default}) or {allowed}", lambda n: n == -1 or 1 <= n <= cpus)
    return integer(allowed, lambda n: 1 <= n <= cpus)


def line_buffered_stdout() -> None:
    """Each line printed reaches stdout as it is written, through a pipe (``| tee``) too, as on
    a terminal: a benchmark's rows as they are measured (where stdout can be reconfigured)."""
    if hasattr(sys.stdout, "reconfigure"):
        sys.stdout.reconfigure(line_buffering=True)
