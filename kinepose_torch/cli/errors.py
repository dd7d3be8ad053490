"""How the command line reports an error: the message alone for the expected kinds (bad
input, options, files, missing extras), the type too (and a request to report it) else."""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["EXPECTED_ERRORS", "describe_error", "print_warning"]

EXPECTED_ERRORS = (ValueError, FileExistsError, FileNotFoundError, ImportError,
                   PermissionError, IsADirectoryError, NotADirectoryError)
"""Errors reported as their message alone (bad input, options, files, missing extras)."""


def describe_error(e: BaseException) -> str:
    """One line for an error: the message of the expected kinds, else the type too."""
    msg = str(e).strip().splitlines()[0] if str(e).strip() else ""
    if isinstance(e, EXPECTED_ERRORS):
        return msg or type(e).__name__
    return f"internal error ({type(e).__name__}: {msg}); please report it (KINEPOSE_DEBUG=1 " \
           "shows the traceback)"


def print_warning(path: Path, note: str) -> None:
    """``kinepose fit: FILE: warning: ...`` on stderr."""
    print(f"kinepose fit: {path.name}: warning: {note}", file=sys.stderr)
