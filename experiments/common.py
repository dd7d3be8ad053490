"""Shared helpers of the experiment scripts: machine description, timing, peak memory, output.

Peak memory: on CUDA ``torch.cuda.max_memory_allocated`` (reset before the measured call);
on CPU the process's resident set size sampled every 2 ms by a background thread, minus its
value at the start (tracemalloc does not see torch's C++ allocations). CPU figures are
therefore "extra RSS at peak", a slight under-estimate for very short calls.
"""

from __future__ import annotations

import json
import math
import os
import platform
import resource
import threading
import time
from pathlib import Path
from typing import Any

import torch

__all__ = [
    "machine_info",
    "machine_line",
    "sync",
    "timed",
    "PeakMemory",
    "to_jsonable",
    "write_json",
    "write_text",
    "md_table",
    "sci",
]


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine_info() -> dict[str, Any]:
    """CPU model, cores, threads, memory, torch / Python versions and CUDA device if any."""
    info: dict[str, Any] = {
        "cpu": _cpu_model(),
        "cpu_cores": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
    try:
        pages = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        info["memory_gib"] = round(pages / 2**30, 1)
    except (ValueError, OSError):
        pass
    try:
        info["load_average"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        pass
    if torch.cuda.is_available():
        info["cuda_device"] = torch.cuda.get_device_name()
        info["cuda"] = torch.version.cuda
    return info


def machine_line(info: dict[str, Any] | None = None) -> str:
    """One-line description for reports."""
    i = info or machine_info()
    s = (f"{i['cpu']}, {i['cpu_cores']} cores ({i['torch_threads']} torch threads), "
         f"torch {i['torch']}, Python {i['python']}")
    if "load_average" in i:
        s += f", load average {i['load_average'][0]}"
    if "cuda_device" in i:
        s += f"; GPU {i['cuda_device']} (CUDA {i['cuda']})"
    return s


def sync(device: torch.device | str | None = None) -> None:
    """Wait for queued CUDA work (no-op on CPU)."""
    dev = torch.device(device) if device is not None else None
    if torch.cuda.is_available() and (dev is None or dev.type == "cuda"):
        torch.cuda.synchronize(dev)


def timed(fn, *args, device=None, **kwargs) -> tuple[Any, float]:
    """``(fn(*args, **kwargs), wall seconds)`` with CUDA synchronisation around the call."""
    sync(device)
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    sync(device)
    return out, time.perf_counter() - t0


def _rss_bytes() -> int:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


class PeakMemory:
    """Context manager: ``peak_bytes`` of the work done inside (see module doc).

    Args:
        device: ``"cpu"`` or a CUDA device.
        interval: CPU sampling period, seconds.
    """

    def __init__(self, device: torch.device | str = "cpu", interval: float = 0.002):
        self.device = torch.device(device)
        self.interval = interval
        self.peak_bytes = 0
        self.method = ""

    def __enter__(self) -> PeakMemory:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
            torch.cuda.reset_peak_memory_stats(self.device)
            self._base = torch.cuda.memory_allocated(self.device)
            self.method = "torch.cuda.max_memory_allocated - allocated before"
            return self
        self.method = "peak RSS sampled every 2 ms - RSS before"
        self._base = _rss_bytes()
        self._peak = self._base
        self._stop = threading.Event()

        def sample() -> None:
            while not self._stop.is_set():
                self._peak = max(self._peak, _rss_bytes())
                time.sleep(self.interval)

        self._thread = threading.Thread(target=sample, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
            self.peak_bytes = torch.cuda.max_memory_allocated(self.device) - self._base
            return
        self._stop.set()
        self._thread.join()
        self._peak = max(self._peak, _rss_bytes())
        self.peak_bytes = max(self._peak - self._base, 0)

    @property
    def peak_mib(self) -> float:
        return self.peak_bytes / 2**20


def to_jsonable(x: Any) -> Any:
    """Tensors, numpy values, paths and dataclass-free containers to JSON types."""
    if torch.is_tensor(x):
        return to_jsonable(x.detach().cpu().tolist())
    if hasattr(x, "tolist") and not isinstance(x, (str, bytes)):
        return to_jsonable(x.tolist())
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, Path):
        return str(x)
    return x


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON (parents created); returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(to_jsonable(obj), indent=2) + "\n")
    return p


def write_text(path: str | Path, text: str) -> Path:
    """Write text (parents created); returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return p


def sci(x: float | None, digits: int = 2) -> str:
    """``7.44e-02`` style, ``-`` for None / NaN."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}e}"


def md_table(headers: list[str], rows: list[list[Any]]) -> str:
    """A GitHub Markdown table."""
    out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out) + "\n"


def config_parser(name: str, description: str):
    """An argument parser whose defaults come from ``configs/experiments/<name>.yaml``.

    jsonargparse (LightningCLI style): the YAML holds every option; ``--config FILE`` reads
    another one on top; any option given on the command line wins. An unknown key, a wrong
    type or a missing config file stops with an error naming it before any work.
    """
    from jsonargparse import ActionConfigFile, ArgumentParser

    default = Path(__file__).resolve().parents[1] / "configs" / "experiments" / f"{name}.yaml"
    ap = ArgumentParser(description=description, default_config_files=[str(default)])
    ap.add_argument("--config", action=ActionConfigFile,
                    help=f"YAML config (defaults: {default.name}); options given after it win")
    return ap
