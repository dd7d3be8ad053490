"""Optuna sweeps on a study database: ``kinepose sweep CONFIG --trials N --out DIR``.

The study lives in a real database — ``sqlite:///DIR/study.db`` by default, any SQLAlchemy
URL (PostgreSQL, MySQL) with ``--storage`` for workers on many machines — so a sweep can be
stopped and resumed: the same command again adds ``N`` trials to the same study. Trials send
heartbeats; a trial whose worker was killed stops beating and is marked ``FAIL`` by the next
worker that starts a trial (never run again under its number, never counted as complete).
``--workers W`` runs ``W`` worker processes against the same study (each its share of the
``N`` trials, its own sampler seed; a grid sweep enqueues its untaken grid points in the
database, so parallel workers never run one twice). Each run rewrites ``DIR/results.csv``
(one row per finished trial: number, parameters, objective, time), ``DIR/results.md`` and
``DIR/objective_vs_params.png``, atomically. The config format is in :mod:`.sweep_config`.
"""

from __future__ import annotations

import csv
import functools
import io
import itertools
import math
import multiprocessing as mp
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import optuna
import torch

from ..core.progress import is_quiet
from ..eval.synthetic import PAPER_ALGORITHMS
from ..io.atomic import atomic_write
from .sweep_config import SweepConfig, load_sweep_config

__all__ = ["run_sweep", "make_objective", "write_results", "open_study", "sampler_seed",
           "ALGORITHMS",
           "load_sweep_config"]

#: The paper's algorithm names -> ``KinePose.fit`` options.
ALGORITHMS = PAPER_ALGORITHMS


def _suggest(trial: optuna.Trial, cfg: SweepConfig) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, p in cfg.space.items():
        lo, hi = float(p.low or 0.0), float(p.high or 0.0)
        if p.type == "categorical":
            out[name] = trial.suggest_categorical(name, list(p.choices or []))
        elif p.type == "int":
            out[name] = trial.suggest_int(name, int(lo), int(hi), step=int(p.step or 1),
                                          log=p.log)
        else:
            out[name] = trial.suggest_float(name, lo, hi, step=p.step, log=p.log)
    return out


@functools.lru_cache(maxsize=4)
def _synthetic(which: str, frames: int, seed: int, dtype: str, skeleton: str):
    from ..core.skeleton import load_skeleton
    from ..eval.synthetic import ablation_sequences, paper_sequences

    make = ablation_sequences if which == "ablation" else paper_sequences
    sk64 = load_skeleton(skeleton, dtype=torch.float64)
    return make(sk64, torch.Generator().manual_seed(seed), frames=frames).to(
        dtype=getattr(torch, dtype))


def _fit_options(options: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    opts = dict(options)
    skeleton = str(opts.pop("skeleton", "kinepose19"))
    alg = opts.pop("algorithm", None)
    if alg is not None:
        if alg not in ALGORITHMS:
            raise ValueError(f"algorithm: one of {list(ALGORITHMS)}, got {alg!r}")
        opts = {**ALGORITHMS[alg], **opts}
    return skeleton, opts


def synthetic_mpjas(cfg: SweepConfig, params: dict[str, Any]) -> tuple[float, dict]:
    """MPJAS (rad) of ``KinePose.fit`` with ``cfg.fit`` and ``params`` on synthetic data."""
    from ..core.skeleton import load_skeleton
    from ..eval.metrics import mpjas
    from ..ik.fitter import KinePose
    from ..ik.options import split_options

    d = cfg.data
    skeleton, opts = _fit_options({**cfg.fit, **params})
    dtype = d.get("dtype", "float32")
    data = _synthetic(d.get("set", "ablation"), d.get("frames", 30), d.get("seed", 0), dtype,
                      "kinepose19")
    sk = load_skeleton(skeleton, dtype=getattr(torch, dtype))
    fit_opts, solver_opts = split_options(opts)
    res = KinePose(sk).fit(data.keypoints, keypoint_format=list(data.keypoint_names),
                           options=fit_opts, solver_options=solver_opts)
    e = mpjas(res.global_rotations, data.gt_global_rotations, skeleton=sk, keep_dims=1)
    attrs = {"fit_s": res.time_s, "fps": res.fps}
    for sp in sorted(set(data.speed)):
        attrs[f"E_{sp}"] = float(e[data.indices(sp)].mean())
    return float(e.mean()), attrs


def link_error(cfg: SweepConfig, params: dict[str, Any]) -> tuple[float, dict]:
    """Mean link-direction error (deg) of the file pipeline (as ``kinepose fit``) over a
    folder of clips; ``data`` (but ``path``), ``fit`` and ``params`` are
    :meth:`FileFitConfig.from_mapping` names."""
    from ..pipeline import FileFitConfig, fit_file, input_files

    options = {k: v for k, v in {**cfg.data, **cfg.fit, **params}.items() if k != "path"}
    config = FileFitConfig.from_mapping(options, where=cfg.path)
    src = Path(cfg.data["path"])
    files = input_files(src) if src.is_dir() else [src]
    errs, t = [], 0.0
    for f in files:
        fitted = fit_file(f, config)
        errs.append(fitted.summary["link_error_deg"])
        t += fitted.summary["fit_s"]
    return sum(errs) / len(errs), {"fit_s": t, "files": len(files)}


def train(cfg: SweepConfig, params: dict[str, Any], trial_dir: Path) -> tuple[float, dict]:
    """Train with ``kinepose-lightning fit`` (config + overrides); its ``metric`` at the end."""
    from .cli import RefinerCLI
    from .data import KeypointDataModule
    from .refiner import RefinerModule

    argv = ["fit", "--config", cfg.data["config"], *map(str, cfg.data.get("args", [])),
            f"--trainer.default_root_dir={trial_dir}",
            f"--trainer.logger.init_args.save_dir={trial_dir}"]
    argv += [f"--{k}={v}" for k, v in params.items()]
    t0 = time.perf_counter()
    warnings.filterwarnings("ignore", message="LightningCLI's args parameter")  # argv is ours
    cli = RefinerCLI(RefinerModule, KeypointDataModule, args=argv,
                     save_config_kwargs={"overwrite": True}, auto_configure_optimizers=False)
    metric = cfg.data.get("metric", "val_mpjas")
    if metric not in cli.trainer.callback_metrics:
        raise ValueError(f"{cfg.path}: objective.data.metric: {metric!r} was not logged; "
                         f"logged: {sorted(cli.trainer.callback_metrics)}")
    return float(cli.trainer.callback_metrics[metric]), {"train_s": time.perf_counter() - t0}


def make_objective(cfg: SweepConfig, out_dir: Path):
    """The Optuna objective of ``cfg`` (objective value; attributes stored on the trial)."""
    def objective(trial: optuna.Trial) -> float:
        params = _suggest(trial, cfg)
        t0 = time.perf_counter()
        if cfg.objective == "synthetic_mpjas":
            value, attrs = synthetic_mpjas(cfg, params)
        elif cfg.objective == "link_error":
            value, attrs = link_error(cfg, params)
        else:
            value, attrs = train(cfg, params, out_dir / "trials" / f"{trial.number:04d}")
        for k, v in {**attrs, "time_s": time.perf_counter() - t0}.items():
            trial.set_user_attr(k, v)
        if not math.isfinite(value):
            raise ValueError(f"objective is {value} for {params}")
        return value

    return objective


# heartbeats and fail_stale_trials are flagged experimental by Optuna; they are what makes a
# killed worker's trial FAIL instead of RUNNING forever
warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)


def open_study(cfg: SweepConfig, storage: str, worker: int = 0) -> optuna.Study:
    """Create or load the study of ``cfg`` in ``storage`` (heartbeats on)."""
    kwargs: dict[str, Any] = {}
    if storage.startswith("sqlite"):
        kwargs["engine_kwargs"] = {"connect_args": {"timeout": 60}}
    rdb = optuna.storages.RDBStorage(storage, heartbeat_interval=cfg.heartbeat_interval,
                                     grace_period=cfg.grace_period, **kwargs)
    direction = (optuna.study.StudyDirection.MAXIMIZE if cfg.direction == "maximize"
                 else optuna.study.StudyDirection.MINIMIZE)
    study = optuna.create_study(storage=rdb, study_name=cfg.name, direction=direction,
                                sampler=_sampler(cfg, cfg.seed + worker), load_if_exists=True)
    done = len(study.get_trials(deepcopy=False))
    if done:  # a resumed study: a fresh stream, not the first run's proposals again
        study.sampler = _sampler(cfg, sampler_seed(cfg.seed, worker, done))
    return study


def sampler_seed(seed: int, worker: int, trials_so_far: int) -> int:
    """The sampler seed of a worker that joins a study holding ``trials_so_far`` trials:
    the config's ``seed + worker`` for a new study; otherwise one drawn from all three
    (:class:`numpy.random.SeedSequence`), so a resumed sweep with a fixed seed proposes new
    points instead of repeating the first run's (reproducible for the same study state)."""
    import numpy as np

    if trials_so_far == 0:
        return seed + worker
    return int(np.random.SeedSequence([seed, worker, trials_so_far]).generate_state(1)[0])


def _sampler(cfg: SweepConfig, seed: int) -> optuna.samplers.BaseSampler:
    if cfg.sampler in ("random", "grid"):  # grid points are enqueued (see _enqueue_grid)
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=4)


def _enqueue_grid(study: optuna.Study, cfg: SweepConfig, trials: int) -> int:
    """Enqueue up to ``trials`` grid points no trial has taken yet; returns how many.

    Workers then pop them from the database one at a time, so parallel workers never run a
    grid point twice (Optuna's ``GridSampler`` can, in parallel); a point whose trial
    failed (e.g. was killed) is enqueued again.
    """
    names = list(cfg.space)
    combos = itertools.product(*(cfg.space[n].grid_values() for n in names))
    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.RUNNING,
              optuna.trial.TrialState.WAITING)
    taken = set()
    for t in study.get_trials(deepcopy=False, states=states):
        params = t.params or t.system_attrs.get("fixed_params", {})
        taken.add(tuple(params.get(n) for n in names))
    todo = [c for c in combos if c not in taken][:trials]
    for c in todo:
        study.enqueue_trial(dict(zip(names, c, strict=True)))
    return len(todo)


def _worker(config: str, storage: str, out_dir: str, trials: int, worker: int) -> None:
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    cfg = load_sweep_config(config)
    study = open_study(cfg, storage, worker)
    bar = worker == 0 and not is_quiet() and sys.stderr.isatty()  # one bar: worker 0's
    study.optimize(make_objective(cfg, Path(out_dir)), n_trials=trials,
                   catch=(ValueError, RuntimeError), show_progress_bar=bar)


def run_sweep(config: str | Path, trials: int, out_dir: str | Path, workers: int = 1,
              storage: str | None = None, log=print) -> dict:
    """Add ``trials`` trials to the sweep's study and rewrite the result files.

    Args:
        config: Sweep YAML (:mod:`.sweep_config`).
        trials: Trials to add in this run (over all workers).
        out_dir: Output folder (``study.db``, ``results.*``, trial folders).
        workers: Worker processes.
        storage: Study database URL (default ``sqlite:///<out_dir>/study.db``).
        log: Where progress lines go.
    Returns:
        ``{"study", "storage", "complete", "failed", "best_value", "best_params", "files"}``.
    Raises:
        ValueError: bad config (before any work), ``trials`` or ``workers`` < 1.
    """
    cfg = load_sweep_config(config)
    if trials < 1 or workers < 1:
        raise ValueError(f"--trials / --workers: must be >= 1, got {trials} / {workers}")
    if cfg.objective == "link_error":
        from ..pipeline import FileFitConfig

        FileFitConfig.check_flat_names(
            [k for k in {**cfg.data, **cfg.fit, **cfg.space} if k != "path"], cfg.path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    storage = storage or f"sqlite:///{(out / 'study.db').resolve()}"
    study = open_study(cfg, storage)  # creates it once, before the workers race to
    before = len(study.get_trials(deepcopy=False))
    optuna.storages.fail_stale_trials(study)  # a killed worker's trial: FAIL, not taken
    if cfg.sampler == "grid":
        asked, trials = trials, _enqueue_grid(study, cfg, trials)
        if trials < asked:
            log(f"sweep {cfg.name}: {trials} grid point(s) left to run (asked for {asked})")
    shares = [trials // workers + (w < trials % workers) for w in range(workers)]
    log(f"sweep {cfg.name}: {trials} trial(s) on {workers} worker(s), study {storage} "
        f"({before} trial(s) so far)")
    t0 = time.perf_counter()
    if trials == 0:
        pass
    elif workers == 1:
        _worker(str(config), storage, str(out), trials, 0)
    else:
        ctx = mp.get_context("spawn")
        procs = [ctx.Process(target=_worker, args=(str(config), storage, str(out), n, w))
                 for w, n in enumerate(shares) if n]
        for p in procs:
            p.start()
        for p in procs:
            p.join()
        bad = [p.exitcode for p in procs if p.exitcode]
        if bad:
            log(f"sweep {cfg.name}: {len(bad)} worker(s) exited with {bad}")
    optuna.storages.fail_stale_trials(study)
    files = write_results(study, cfg, out)
    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    failed = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.FAIL,))
    summary = {"study": cfg.name, "storage": storage, "complete": len(done),
               "failed": len(failed), "wall_s": time.perf_counter() - t0, "files": files}
    if done:
        summary.update(best_value=study.best_value, best_params=study.best_params)
        log(f"sweep {cfg.name}: {len(done)} complete, {len(failed)} failed; best "
            f"{study.best_value:.6g} at {study.best_params} ({summary['wall_s']:.1f} s)")
    return summary


def _rows(study: optuna.Study, cfg: SweepConfig) -> list[dict]:
    rows = []
    for t in study.get_trials(deepcopy=False):
        if t.state != optuna.trial.TrialState.COMPLETE:
            continue
        row = {"trial": t.number, **{n: t.params.get(n) for n in cfg.space},
               "objective": t.value, "time_s": t.user_attrs.get("time_s")}
        row.update({k: v for k, v in t.user_attrs.items() if k != "time_s"})
        rows.append(row)
    return rows


def write_results(study: optuna.Study, cfg: SweepConfig, out: Path) -> list[str]:
    """Rewrite ``results.csv``, ``results.md`` and the objective-vs-parameter plot."""
    rows = _rows(study, cfg)
    keys = list(dict.fromkeys(k for r in rows for k in r)) or ["trial", *cfg.space, "objective"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    with atomic_write(out / "results.csv", overwrite=True) as fh:
        fh.write(buf.getvalue())
    states = [t.state.name for t in study.get_trials(deepcopy=False)]
    lines = [f"# Sweep `{cfg.name}`\n",
             f"Objective: {cfg.objective} ({cfg.direction}), sampler {cfg.sampler}; "
             f"{states.count('COMPLETE')} complete, {states.count('FAIL')} failed, "
             f"{states.count('RUNNING')} running trial(s).\n"]
    rev = cfg.direction == "maximize"
    ranked = sorted(rows, key=lambda r: r["objective"], reverse=rev)
    head = ["trial", *cfg.space, "objective", "time s"]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for r in ranked:
        cells = [str(r["trial"]), *(_fmt(r[n]) for n in cfg.space), f"{r['objective']:.5g}",
                 f"{r['time_s']:.2f}" if r.get("time_s") is not None else "-"]
        lines.append("| " + " | ".join(cells) + " |")
    with atomic_write(out / "results.md", overwrite=True) as fh:
        fh.write("\n".join(lines) + "\n")
    files = [str(out / "results.csv"), str(out / "results.md")]
    plot = _plot(rows, cfg, out / "objective_vs_params.png")
    return files + ([plot] if plot else [])


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _plot(rows: list[dict], cfg: SweepConfig, path: Path) -> str | None:
    try:
        import matplotlib
    except ImportError:
        return None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(cfg.space)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.4), squeeze=False)
    for ax, n in zip(axes[0], names, strict=True):
        xs = [r[n] for r in rows]
        ys = [r["objective"] for r in rows]
        if cfg.space[n].type == "categorical":
            cats = [str(c) for c in cfg.space[n].choices or []]
            ax.scatter([cats.index(str(x)) for x in xs], ys)
            ax.set_xticks(range(len(cats)), cats)
        else:
            ax.scatter(xs, ys)
            if cfg.space[n].log:
                ax.set_xscale("log")
        ax.set_xlabel(n)
        ax.set_ylabel(f"objective ({cfg.objective})")
        ax.grid(alpha=0.3)
    fig.suptitle(f"sweep {cfg.name}: {len(rows)} complete trials")
    fig.tight_layout()
    with atomic_write(path, "wb", overwrite=True) as fh:
        fig.savefig(fh, format="png", dpi=90)
    plt.close(fig)
    return str(path)
