"""Sweep configs (``configs/sweeps/*.yaml``): parsed and checked before any work starts.

Schema (unknown keys, wrong types and missing files are a ``ValueError`` naming the key and
the file)::

    name: temporal_weight            # Optuna study name (default: the file's stem)
    direction: minimize              # or maximize
    sampler: {type: tpe, seed: 0}    # tpe | random | grid (grid: every combination once)
    heartbeat: {interval: 5, grace: 20}   # seconds; a trial silent for `grace` is failed
    objective:
      kind: synthetic_mpjas          # synthetic_mpjas | link_error | train
      data: {...}                    # per kind, see below
      fit: {mode: sequence}          # fixed KinePose.fit options (synthetic / link_error)
    space:                           # what the sampler chooses, by name
      temporal_weight: {type: float, low: 0.0, high: 2.0}
      algorithm: {type: categorical, choices: [2_5, seq]}

Objective kinds:

* ``synthetic_mpjas``: MPJAS (rad) vs ground truth on the paper's synthetic sequences;
  ``data: {set: ablation|paper, frames: 30, seed: 0, dtype: float32|float64}``. Parameters
  are ``KinePose.fit`` options (``temporal_weight``, ``mode``, ``patch_size``, ``method``,
  ``init``, ``warm_start``, ``max_iter``), ``algorithm`` (the paper's ``1a``, ``1b``,
  ``2_3``, ``2_5`` or ``seq``) or ``skeleton`` (a built-in name or YAML: the ROM set).
* ``link_error``: mean link-direction error (deg) of the file pipeline (as ``kinepose fit``)
  over a folder of real clips; ``data: {path: DIR, format: h36m17, ...}`` takes any
  :class:`~kinepose_torch.pipeline.FileFitConfig` field (``up_axis``, ``units``, ``fps``,
  ...); ``fit`` and the parameters are its fields or ``KinePose.fit`` options
  (``temporal_weight``, ``mode``, ``patch_size``, ``method``, ``skeleton``, ...).
* ``train``: trains with ``kinepose-lightning fit``; ``data: {config: PATH, metric:
  val_mpjas, args: [...]}``; parameters are dotted LightningCLI keys (``model.lr``).

Parameter types: ``float`` / ``int`` (``low``, ``high``, optional ``log``, ``step``) and
``categorical`` (``choices``). The grid sampler needs ``choices`` or a ``step``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

__all__ = ["SweepConfig", "ParamSpec", "load_sweep_config", "parse_sweep_config",
           "OBJECTIVES", "SAMPLERS"]

OBJECTIVES = ("synthetic_mpjas", "link_error", "train")
SAMPLERS = ("tpe", "random", "grid")
_TOP = {"name", "direction", "sampler", "heartbeat", "objective", "space"}
_FIT_KEYS = {"temporal_weight", "mode", "patch_size", "method", "init", "warm_start",
             "max_iter", "algorithm", "skeleton"}
_SYNTH_DATA = {"set": str, "frames": int, "seed": int, "dtype": str}


@dataclass
class ParamSpec:
    """One searched parameter."""

    name: str
    type: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None
    choices: list | None = None

    def grid_values(self) -> list:
        """The values a grid sampler visits."""
        if self.type == "categorical":
            return list(self.choices or [])
        lo, hi, step = float(self.low or 0.0), float(self.high or 0.0), float(self.step or 1.0)
        n = int(round((hi - lo) / step))
        vals = [lo + i * step for i in range(n + 1)]
        return [int(v) for v in vals] if self.type == "int" else vals


@dataclass
class SweepConfig:
    """A parsed sweep config (see module doc)."""

    name: str
    path: str
    direction: str
    sampler: str
    seed: int
    heartbeat_interval: int
    grace_period: int
    objective: str
    data: dict[str, Any]
    fit: dict[str, Any]
    space: dict[str, ParamSpec] = field(default_factory=dict)


def _err(src: str, key: str, msg: str) -> ValueError:
    return ValueError(f"{src}: {key}: {msg}")


def _mapping(x: Any, src: str, key: str, allowed: set[str] | None = None) -> dict:
    if x is None:
        return {}
    if not isinstance(x, dict):
        raise _err(src, key, f"expected a mapping, got {type(x).__name__}")
    if allowed is not None:
        bad = sorted(set(x) - allowed)
        if bad:
            raise _err(src, f"{key}.{bad[0]}" if key else bad[0],
                       f"unknown key; known: {sorted(allowed)}")
    return x


def _typed(x: Any, typ: type | tuple, src: str, key: str) -> Any:
    ok = isinstance(x, typ) and not (typ in (int, float, (int, float)) and isinstance(x, bool))
    if not ok:
        names = typ.__name__ if isinstance(typ, type) else " or ".join(t.__name__ for t in typ)
        raise _err(src, key, f"expected {names}, got {type(x).__name__} {x!r}")
    return x


def _param(name: str, spec: Any, src: str, sampler: str) -> ParamSpec:
    key = f"space.{name}"
    spec = _mapping(spec, src, key, {"type", "low", "high", "log", "step", "choices"})
    typ = _typed(spec.get("type", "float"), str, src, f"{key}.type")
    if typ not in ("float", "int", "categorical"):
        raise _err(src, f"{key}.type", f"float, int or categorical, got {typ!r}")
    if typ == "categorical":
        choices = _typed(spec.get("choices"), list, src, f"{key}.choices")
        if not choices:
            raise _err(src, f"{key}.choices", "needs at least one value")
        extra = sorted(set(spec) - {"type", "choices"})
        if extra:
            raise _err(src, f"{key}.{extra[0]}", "not used by a categorical parameter")
        return ParamSpec(name, typ, choices=choices)
    num = (int, float) if typ == "float" else int
    for k in ("low", "high"):
        if k not in spec:
            raise _err(src, f"{key}.{k}", "missing")
        _typed(spec[k], num, src, f"{key}.{k}")
    lo, hi = spec["low"], spec["high"]
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise _err(src, key, f"need finite low <= high, got {lo}, {hi}")
    log = _typed(spec.get("log", False), bool, src, f"{key}.log")
    step = spec.get("step")
    if step is not None and not (_typed(step, num, src, f"{key}.step") > 0):
        raise _err(src, f"{key}.step", f"must be > 0, got {step}")
    if log and lo <= 0:
        raise _err(src, f"{key}.low", f"must be > 0 with log: true, got {lo}")
    if sampler == "grid" and step is None:
        raise _err(src, key, "the grid sampler needs choices or a step")
    return ParamSpec(name, typ, float(lo) if typ == "float" else lo,
                     float(hi) if typ == "float" else hi, log, step)


def parse_sweep_config(data: Any, source: str = "<sweep>") -> SweepConfig:
    """Check a sweep mapping (see module doc) and return a :class:`SweepConfig`.

    Raises:
        ValueError: unknown key, wrong type, missing file, empty space — naming the key.
    """
    top = _mapping(data, source, "", _TOP)
    if not top:
        raise ValueError(f"{source}: empty sweep config")
    direction = _typed(top.get("direction", "minimize"), str, source, "direction")
    if direction not in ("minimize", "maximize"):
        raise _err(source, "direction", f"minimize or maximize, got {direction!r}")
    smp = _mapping(top.get("sampler"), source, "sampler", {"type", "seed"})
    sampler = _typed(smp.get("type", "tpe"), str, source, "sampler.type")
    if sampler not in SAMPLERS:
        raise _err(source, "sampler.type", f"one of {SAMPLERS}, got {sampler!r}")
    seed = _typed(smp.get("seed", 0), int, source, "sampler.seed")
    hb = _mapping(top.get("heartbeat"), source, "heartbeat", {"interval", "grace"})
    interval = _typed(hb.get("interval", 5), int, source, "heartbeat.interval")
    grace = _typed(hb.get("grace", 4 * interval), int, source, "heartbeat.grace")
    if interval < 1 or grace <= interval:
        raise _err(source, "heartbeat", f"need interval >= 1 and grace > interval, got "
                   f"{interval}, {grace}")
    if "objective" not in top:
        raise _err(source, "objective", "missing")
    obj = _mapping(top["objective"], source, "objective", {"kind", "data", "fit"})
    kind = _typed(obj.get("kind", "synthetic_mpjas"), str, source, "objective.kind")
    if kind not in OBJECTIVES:
        raise _err(source, "objective.kind", f"one of {OBJECTIVES}, got {kind!r}")
    data = dict(_mapping(obj.get("data"), source, "objective.data"))
    fit = dict(_mapping(obj.get("fit"), source, "objective.fit"))
    base = Path(source).parent if source != "<sweep>" else Path(".")
    if kind == "synthetic_mpjas":
        _mapping(data, source, "objective.data", set(_SYNTH_DATA))
        for k, t in _SYNTH_DATA.items():
            if k in data:
                _typed(data[k], t, source, f"objective.data.{k}")
        if data.get("set", "ablation") not in ("ablation", "paper"):
            raise _err(source, "objective.data.set", f"ablation or paper, got {data['set']!r}")
        if data.get("dtype", "float32") not in ("float32", "float64"):
            raise _err(source, "objective.data.dtype", f"float32 or float64, got "
                       f"{data['dtype']!r}")
        _mapping(fit, source, "objective.fit", _FIT_KEYS)
    elif kind == "link_error":
        if "path" not in data:
            raise _err(source, "objective.data.path", "missing (a folder of keypoint files)")
        data["path"] = str(_existing(data["path"], base, source, "objective.data.path"))
    else:
        if "config" not in data:
            raise _err(source, "objective.data.config", "missing (a kinepose-lightning config)")
        _mapping(data, source, "objective.data", {"config", "metric", "args"})
        data["config"] = str(_existing(data["config"], base, source, "objective.data.config"))
        _typed(data.get("metric", "val_mpjas"), str, source, "objective.data.metric")
        _typed(data.get("args", []), list, source, "objective.data.args")
        if fit:
            raise _err(source, "objective.fit", "not used by kind 'train' (use data.args)")
    space = _mapping(top.get("space"), source, "space")
    if not space:
        raise _err(source, "space", "missing or empty: name at least one parameter")
    if kind == "synthetic_mpjas":
        bad = sorted(set(space) - _FIT_KEYS)
        if bad:
            raise _err(source, f"space.{bad[0]}", f"not a fit option; known: {sorted(_FIT_KEYS)}")
    params = {n: _param(n, s, source, sampler) for n, s in space.items()}
    name = _typed(top.get("name", Path(source).stem), str, source, "name")
    return SweepConfig(name, source, direction, sampler, seed, interval, grace, kind, data, fit,
                       params)


def _existing(p: Any, base: Path, src: str, key: str) -> Path:
    path = Path(_typed(p, str, src, key))
    for cand in (path, base / path):
        if cand.exists():
            return cand.resolve()
    raise _err(src, key, f"{p}: no such file or folder")


def load_sweep_config(path: str | Path) -> SweepConfig:
    """Read and check a sweep YAML file.

    Raises:
        ValueError: missing file, invalid YAML, or see :func:`parse_sweep_config`.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: sweep config not found")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{p}: not valid YAML: {e}") from None
    return parse_sweep_config(data, str(p))
