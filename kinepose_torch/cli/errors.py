"""How the command line reports an error: the message alone for the expected kinds (bad
input, options, files, missing extras), the type too (and a request to report it) else."""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

__all__ = ["EXPECTED_ERRORS", "describe_error", "print_warning", "cli_terms", "strict_exit",
           "STRICT_EXIT"]

#: API spellings in library messages -> the command line's (the library words its messages
#: for Python callers; the command line says what to type).
_CLI_TERMS = (
    (re.compile(r"\boverwrite=True\b"), "--force"),
    (re.compile(r"\b(?:keypoint_)?format='([^']+)'"), r"--format \1"),
    (re.compile(r"\bsubject_height\b(?!=)"), "--subject-height"),
    (re.compile(r"\bkey=\.\.\. \(CLI: --key NAME; "), "--key NAME ("),
)


def cli_terms(msg: str) -> str:
    """``msg`` with the library's option spellings replaced by the command line's
    (``pass overwrite=True`` -> ``pass --force``, ``format='coco17'`` -> ``--format coco17``)."""
    for pattern, repl in _CLI_TERMS:
        msg = pattern.sub(repl, msg)
    return msg


EXPECTED_ERRORS = (ValueError, FileExistsError, FileNotFoundError, ImportError,
                   PermissionError, IsADirectoryError, NotADirectoryError)
"""Errors reported as their message alone (bad input, options, files, missing extras)."""


def describe_error(e: BaseException) -> str:
    """One line for an error: the message of the expected kinds, else the type too."""
    msg = cli_terms(str(e).strip().splitlines()[0]) if str(e).strip() else ""
    if isinstance(e, EXPECTED_ERRORS):
        return msg or type(e).__name__
    return f"internal error ({type(e).__name__}: {msg}); please report it (KINEPOSE_DEBUG=1 " \
           "shows the traceback)"


def print_warning(path: Path, note: str) -> None:
    """``kinepose fit: FILE: warning: ...`` on stderr."""
    print(f"kinepose fit: {path.name}: warning: {cli_terms(note)}", file=sys.stderr)


STRICT_EXIT = 3
"""Exit code of ``kinepose fit --strict`` when the fit gave a warning (errors give 1)."""


def strict_exit(args: Any, warnings: list[str]) -> int:
    """0, or :data:`STRICT_EXIT` with ``--strict`` when there are warnings (said on stderr)."""
    if getattr(args, "strict", False) and warnings:
        print(f"kinepose fit: --strict: {len(warnings)} warning(s); exit code {STRICT_EXIT}",
              file=sys.stderr)
        return STRICT_EXIT
    return 0
