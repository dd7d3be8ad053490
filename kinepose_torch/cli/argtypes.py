"""Argument value types and argv clean-up of the ``kinepose`` command line (no torch import:
the parser is built before any command runs, so ``kinepose --help`` answers at once)."""

from __future__ import annotations

import argparse
import math

__all__ = ["positive_float", "nonnegative_float", "positive_int", "normalize_argv"]


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{what}, got {text!r}")
    return v


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    v = _number(text, "must be a positive number")
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


def nonnegative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    v = _number(text, "must be a number >= 0")
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}")
    return v


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return v


def _dash_value_options(parser: argparse.ArgumentParser) -> set[str]:
    """Option strings (in every sub-command) whose choices include values starting with -."""
    found: set[str] = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sp in action.choices.values():
                found |= _dash_value_options(sp)
        elif action.option_strings and action.choices and any(
                isinstance(c, str) and c.startswith("-") for c in action.choices):
            found.update(action.option_strings)
    return found


def normalize_argv(argv: list[str], parser: argparse.ArgumentParser) -> list[str]:
    """Join ``--up-axis -y`` into ``--up-axis=-y`` for options whose values may start with
    a dash (argparse would read ``-y`` as an option otherwise)."""
    opts = _dash_value_options(parser)
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            out.extend(argv[i:])
            break
        if tok in opts and i + 1 < len(argv) and argv[i + 1].startswith("-") \
                and len(argv[i + 1]) > 1 and not argv[i + 1].startswith("--"):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out
