"""``kinepose warmup``, and what a fit does while the numba kernels are not compiled yet.

numba compiles the kernels once (about a minute of CPU on a 2-core machine) and caches them on
disk; every later process loads them in about a second. ``kinepose warmup`` does it after
installing. Without it, the first ``kinepose fit`` of a file (or ``demo``) run in a terminal
does not wait: it starts the compile in a background process (niced) and fits with the torch
implementation (the same results, tested), saying so on stderr. A folder fit, or one whose
stderr is not a terminal (scripts, CI), compiles first and says so, as the kernels pay for
themselves over many files.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = ["add_warmup_arguments", "run_warmup_command", "BACKGROUND_MESSAGE", "COMPILE_MESSAGE",
           "first_run", "start_background_warmup"]

COMPILE_MESSAGE = ("kinepose: first run: compiling the numba kernels, about a minute, once "
                   "(cached on disk for later runs; `kinepose warmup` does it ahead)")

BACKGROUND_MESSAGE = ("kinepose: first run: the numba kernels are compiling in the background "
                      "(about a minute, once; `kinepose warmup` waits for them); this run uses "
                      "the torch implementation")


def add_warmup_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``kinepose warmup`` (none)."""
    parser.description = ("Compile the numba kernels of the fit and write them to numba's "
                          "on-disk cache (run once after installing; later runs load them).")


def _pid_file() -> Path:
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(tempfile.gettempdir()) / f"kinepose_torch-warmup-{uid}.pid"


def _running(pid_file: Path) -> bool:
    """Whether the process named in ``pid_file`` is alive."""
    try:
        os.kill(int(pid_file.read_text().strip()), 0)
    except (OSError, ValueError):
        return False
    return True


def start_background_warmup() -> None:
    """``kinepose warmup`` in a detached, niced process (output discarded); none if one
    started by an earlier fit still runs."""
    pid_file = _pid_file()
    if _running(pid_file):
        return

    def lower_priority() -> None:  # pragma: no cover - runs in the child
        with contextlib.suppress(OSError):
            os.nice(10)

    child = subprocess.Popen([sys.executable, "-m", "kinepose_torch", "warmup"],
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True,
                             preexec_fn=lower_priority if os.name == "posix" else None)
    with contextlib.suppress(OSError):
        pid_file.write_text(str(child.pid))


@contextlib.contextmanager
def first_run(command: str, background: bool,
              spawn: Callable[[], None] = start_background_warmup) -> Iterator[None]:
    """Run a command while the kernels may be uncompiled: nothing to do when they are cached
    (or the command fits nothing); else, with ``background``, :func:`spawn` the compile and run
    on the torch path (:data:`BACKGROUND_MESSAGE`), without, the fit compiles them
    (:data:`COMPILE_MESSAGE`)."""
    from ..core.progress import message
    from ..kernels.support import kernels_cached, switched_off

    if command not in ("fit", "demo") or kernels_cached():
        yield
        return
    if not background:
        message(COMPILE_MESSAGE)
        yield
        return
    spawn()
    message(BACKGROUND_MESSAGE)
    with switched_off("lm", "setup"):
        yield


def run_warmup_command(args: argparse.Namespace) -> int:
    """``kinepose warmup``: returns 0 once the cache is complete (or numba is not installed)."""
    from ..ik.warmup import warm_up

    print("kinepose warmup: compiling the numba kernels (about a minute the first time) ...",
          flush=True)
    out = warm_up()
    if not out["numba"]:
        print("kinepose warmup: numba is not installed (pip install 'kinepose_torch[fast]'): "
              "the torch implementation runs, nothing to compile")
        return 0
    state = "were already cached" if out["cached_before"] else "compiled and cached"
    print(f"kinepose warmup: kernels {state} ({out['seconds']:.1f} s)")
    if not out["cached_after"]:
        print("kinepose warmup: error: numba could not write its cache (set NUMBA_CACHE_DIR "
              "to a writable folder)", file=sys.stderr)
        return 1
    return 0
