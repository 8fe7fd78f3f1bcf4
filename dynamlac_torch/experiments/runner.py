"""One training run of B learners with result files, checkpoints and resumption.

``run(config, out_dir)`` writes, in ``out_dir``:

* ``config.json`` — the full configuration (a rerun with another configuration is refused);
* ``checkpoint.pt`` — after every learning episode: memories, traces, rollout state, noise
  counters, learning curves so far, wall time (written atomically: temporary file, then rename);
* ``curves.csv`` — columns ``learner, seed, episode, return`` (greedy return after each episode);
* ``summary.json`` — configuration, rise times under both rules, their statistics, wall time and
  planning counts.

Rerunning on the same directory resumes from the checkpoint (or returns the finished summary).

torchrl's deep baselines (``torchrl_soft_ac``, ``torchrl_td3``) write the same files; their
learners train one after another, their checkpoint holds the finished learners' curves and the
current learner's full training state, and their summary adds ``learner_wall_s`` [B].
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import torch
from torchrl.trainers import Trainer, TrainerHookBase

from .._validation import check_choice, check_int
from ..baselines import DEEP_ALGORITHMS, DeepRLParams, canonical_deep_algorithm
from ..envs.presets import get_env_preset
from ..params import PARAM_SETS, get_preset, param_set_preset, reference_preset
from ..trainers import SETTINGS, LLRActorCriticTrainer, converged_rule, make_trainer
from ..trainers.trainer import make_env_trainer
from .files import atomic_torch_save, atomic_write_text
from .grids import THRESHOLDS
from .loggers import LOGGERS, EpisodeLogger, make_logger
from .stats import cell_stats, first_above, k_in_a_row

#: ``RunConfig.env`` of the paper's DC-motor pendulum.
PLANT = "pendulum_swingup"

__all__ = ["PLANT", "RunConfig", "atomic_write_text", "load_summary", "run", "summarize_curves"]


@dataclass(frozen=True)
class RunConfig:
    """What one run trains (all fields are written to ``config.json``).

    Attributes:
        algorithm: ``sac`` (= ``standard_ac``), ``mlac``, ``dyna_sac`` or ``dyna_mlac``; or one of
            torchrl's deep baselines ``torchrl_soft_ac`` / ``torchrl_td3``
            (:mod:`~dynamlac_torch.baselines`), whose ``overrides`` are
            :class:`~dynamlac_torch.baselines.DeepRLParams` fields.
        setting: ``hard`` (±1.5 V, threshold −1700) or ``normal`` (±3 V, threshold −1000).
        episodes: learning episodes E ≥ 1.
        seeds: one seed per learner (B = len(seeds)).
        planning_steps: P for the Dyna algorithms (None: the preset's 64); None for SAC/MLAC.
        overrides: learner-parameter overrides, e.g. ``{"critic_memory": 250, "critic_k": 5}``.
        planner_overrides: planner-parameter overrides (Dyna only), e.g.
            ``{"sim_actor_lr": 0.015, "sim_critic_lr": 0.1}``.
        reference_mode: every replayable artefact of the authors' code at once
            (:func:`~dynamlac_torch.params.reference_preset`); ``overrides`` apply after it.
        dtype: ``float64`` or ``float32``: the env's and every memory's dtype (None: the
            algorithm's own, ``float64`` for the LLR learners, ``float32`` for the torchrl
            baselines, whose networks are float32 only).
        env: ``pendulum_swingup`` (the paper's plant, ``setting`` picks its bound) or an env
            preset of :mod:`~dynamlac_torch.envs.presets` (e.g. ``gym:Pendulum-v1``), whose
            parameter changes apply before ``overrides``.
        param_set: ``table1`` (the paper's Table I, default) or ``fig2b_files`` (the rates the
            authors' ±3 V result files were made with,
            :func:`~dynamlac_torch.params.fig2b_files_preset`), applied after
            ``reference_mode`` and before ``overrides``.
        rise_k: window of the k_in_a_row rule.
        stop_when_converged: stop once every learner met both rules (spec §13.5); rise
            times are unaffected, later curve values are absent.
    """

    algorithm: str
    setting: str
    episodes: int
    seeds: tuple[int, ...]
    planning_steps: int | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    rise_k: int = 3
    stop_when_converged: bool = False
    planner_overrides: dict[str, Any] = field(default_factory=dict)
    reference_mode: bool = False
    dtype: str | None = None
    env: str = "pendulum_swingup"
    param_set: str = "table1"

    def __post_init__(self) -> None:
        deep = canonical_deep_algorithm(self.algorithm)
        if deep is not None:
            self._check_deep(deep)
            return
        preset = get_preset(self.algorithm)
        object.__setattr__(self, "algorithm", preset.name)
        self._check_common()
        if self.planning_steps is not None:
            if preset.planner is None:
                raise ValueError(
                    f"planning_steps applies to the Dyna algorithms, not {preset.name}"
                )
            check_int("planning_steps", self.planning_steps, 1)
        if self.planner_overrides and preset.planner is None:
            raise ValueError(f"planner_overrides apply to the Dyna algorithms, not {preset.name}")
        check_choice("dtype", self.dtype, ("float64", "float32"))
        check_choice("param_set", self.param_set, PARAM_SETS)
        if self.env != PLANT:
            get_env_preset(self.env)  # a clear error for an unknown env
        if not isinstance(self.reference_mode, bool):
            raise TypeError(f"reference_mode must be a bool, got {self.reference_mode!r}")
        self.preset()  # validates the overrides (LearnerParams checks every field)

    def _check_common(self) -> None:
        check_choice("setting", self.setting, tuple(SETTINGS))
        check_int("episodes", self.episodes, 1)
        seeds = tuple(int(s) for s in self.seeds)
        if not seeds:
            raise ValueError("seeds must hold at least one seed")
        if any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
            raise ValueError(f"seeds must be distinct integers >= 0, got {list(seeds)}")
        object.__setattr__(self, "seeds", seeds)
        check_int("rise_k", self.rise_k, 1)
        if self.dtype is None:
            object.__setattr__(self, "dtype", self.default_dtype)

    def _check_deep(self, algorithm: str) -> None:
        object.__setattr__(self, "algorithm", algorithm)
        self._check_common()
        for name, value, default in (
            ("planning_steps", self.planning_steps, None),
            ("planner_overrides", self.planner_overrides, {}),
            ("reference_mode", self.reference_mode, False),
            ("env", self.env, PLANT),
            ("param_set", self.param_set, "table1"),
        ):
            if value != default:
                raise ValueError(
                    f"{name} does not apply to {algorithm} (torchrl's deep baseline on the "
                    f"paper's plant); got {value!r}"
                )
        if self.dtype != "float32":
            raise ValueError(
                f"dtype of {algorithm} must be 'float32' (float32 networks), got {self.dtype!r}"
            )
        self.preset()  # validates the overrides

    @property
    def is_deep(self) -> bool:
        """True for torchrl's deep baselines (:data:`~dynamlac_torch.baselines.DEEP_ALGORITHMS`)."""
        return self.algorithm in DEEP_ALGORITHMS

    @property
    def default_dtype(self) -> str:
        """The algorithm's own dtype: float32 for torchrl's baselines, float64 for the LLR ones."""
        return "float32" if self.is_deep else "float64"

    @property
    def threshold(self) -> float:
        if self.env != PLANT:
            return get_env_preset(self.env).threshold
        return THRESHOLDS[self.setting]

    def preset(self):
        """The learner's parameters: an :class:`~dynamlac_torch.params.AlgorithmPreset`, or for
        the torchrl baselines their :class:`~dynamlac_torch.baselines.DeepRLParams`."""
        if self.is_deep:
            return DeepRLParams.with_overrides(self.overrides)
        preset = get_preset(self.algorithm)
        if self.reference_mode:
            preset = reference_preset(preset)
        preset = param_set_preset(preset, self.param_set)
        if self.env != PLANT:
            preset = get_env_preset(self.env).apply(preset)
        if self.overrides:
            unknown = set(self.overrides) - set(preset.learner.__dataclass_fields__)
            if unknown:
                raise ValueError(f"overrides: unknown learner parameter(s) {sorted(unknown)}")
            preset = replace(preset, learner=replace(preset.learner, **self.overrides))
        if self.planner_overrides:
            unknown = set(self.planner_overrides) - set(preset.planner.__dataclass_fields__)
            if unknown:
                raise ValueError(
                    f"planner_overrides: unknown planner parameter(s) {sorted(unknown)}"
                )
            preset = replace(preset, planner=replace(preset.planner, **self.planner_overrides))
        if self.planning_steps is not None:
            preset = preset.with_planning_steps(self.planning_steps)
        return preset

    def to_dict(self) -> dict:
        d = asdict(self)
        d["seeds"] = list(self.seeds)
        # Fields at their defaults that older versions did not have are left out, so the
        # config.json of every earlier run still matches (and resumes).
        for name, default in (
            ("planner_overrides", {}),
            ("reference_mode", False),
            ("dtype", self.default_dtype),
            ("env", PLANT),
            ("param_set", "table1"),
        ):
            if d[name] == default:
                del d[name]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> RunConfig:
        d = dict(d)
        d["seeds"] = tuple(d["seeds"])
        return cls(**d)


def summarize_curves(curves: torch.Tensor, config: RunConfig) -> dict:
    """Rise times per learner (both rules and the threshold − 100 robustness column) and stats."""
    thr, k = config.threshold, config.rise_k
    rows = [c.tolist() for c in curves]
    fa = [first_above(c, thr) for c in rows]
    kr = [k_in_a_row(c, thr, k) for c in rows]
    relaxed = [first_above(c, thr - 100) for c in rows]
    return {
        "threshold": thr,
        "rise_times": {
            "first_above": fa,
            "k_in_a_row": kr,
            "k_in_a_row_window_end": [None if r is None else r + k - 1 for r in kr],
            "first_above_relaxed": relaxed,
        },
        "stats": {
            "first_above": cell_stats(fa).as_dict(),
            "k_in_a_row": cell_stats(kr).as_dict(),
            "first_above_relaxed": cell_stats(relaxed).as_dict(),
        },
        "final_return_mean": float(curves[:, -1].mean()) if curves.shape[1] else math.nan,
    }


class _CheckpointHook(TrainerHookBase):
    """Writes the run's checkpoint after every evaluated episode (``post_steps_log``)."""

    def __init__(self, save) -> None:
        self.save = save

    def __call__(self, batch=None):
        if batch is not None and bool(batch["next", "done"].all()):
            self.save()

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state_dict: dict) -> None:
        return

    def register(self, trainer: Trainer, name: str = "run_checkpoint") -> None:
        trainer.register_op("post_steps_log", self)


def _first_line(err: BaseException) -> str:
    lines = str(err).strip().splitlines()
    return lines[0][:200] if lines else ""


#: Test-only switch: a marker file path; the first checkpoint written while the variable is set
#: and the marker is absent creates the marker and kills the process (as a crashed worker).
TEST_EXIT_ENV = "DYNAMLAC_TEST_EXIT_AFTER_CHECKPOINT"


def _test_exit_after_checkpoint() -> None:
    marker = os.environ.get(TEST_EXIT_ENV)
    if marker and not os.path.exists(marker):
        with open(marker, "w") as f:
            f.write(str(os.getpid()))
        os._exit(1)


def load_summary(out_dir: str, *, warn: bool = True) -> dict | None:
    """The finished run's summary, or None if the run is not finished or its files are corrupt
    (then, with ``warn``, a warning names the file: the run will be recomputed)."""
    path = os.path.join(out_dir, "summary.json")
    if not os.path.exists(path):
        return None
    try:
        with open(path) as f:
            summary = json.load(f)
        complete = summary["finished"] is True and summary["config"]["episodes"] >= 1
        # The curves must be the ones the summary was computed from (a truncated or edited
        # curves.csv is detected and the run recomputed, never silently used).
        with open(os.path.join(out_dir, "curves.csv"), "rb") as f:
            complete = complete and hashlib.sha256(f.read()).hexdigest() == summary["curves_sha256"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        if warn:
            warnings.warn(
                f"ignoring {path!r} ({type(err).__name__}: {_first_line(err)}); "
                "the run is recomputed",
                stacklevel=2,
            )
        return None
    if not complete and warn:
        warnings.warn(
            f"ignoring {path!r}: it does not describe a finished run of its curves.csv; "
            "the run is recomputed",
            stacklevel=2,
        )
    return summary if complete else None


def _check_config(out_dir: str, config: RunConfig) -> None:
    path = os.path.join(out_dir, "config.json")
    if os.path.exists(path):
        try:
            with open(path) as f:
                old = json.load(f)
        except ValueError:
            old = None
        if old is not None and old != config.to_dict():
            raise ValueError(
                f"output directory {out_dir!r} holds results of a different configuration "
                f"({old}); choose another --out"
            )
    atomic_write_text(path, json.dumps(config.to_dict(), indent=2) + "\n")


def run(
    config: RunConfig,
    out_dir: str,
    *,
    progress: bool = False,
    on_episode=None,
    logger: str | None = None,
    logger_name: str = "run",
    logger_group: str | None = None,
    log_dir: str | None = None,
) -> dict:
    """Train (or resume, or return) the run of ``config`` in ``out_dir``; returns its summary.

    Args:
        logger: a torchrl logger kind (``csv``, ``tensorboard``, ``wandb``, ``mlflow``) writing
            under ``<out_dir>/logs/`` (see :mod:`~dynamlac_torch.experiments.loggers`), or None.
        logger_name: the logger run's (experiment's) name.
        logger_group: the wandb group (a sweep's name).
        log_dir: where ``logs/`` goes (default ``out_dir``; a sweep's cells share the sweep's).
    """
    if logger is not None:
        check_choice("logger", logger, LOGGERS)
    os.makedirs(out_dir, exist_ok=True)
    _check_config(out_dir, config)
    done = load_summary(out_dir)
    if done is not None:
        return done
    ckpt_path = os.path.join(out_dir, "checkpoint.pt")
    state = _load_checkpoint(ckpt_path, config)
    if config.is_deep:
        log = _run_logger(config, out_dir, state, logger, logger_name, logger_group, log_dir)
        return _run_deep(config, out_dir, ckpt_path, state, on_episode, log)
    episodes_done = 0 if state is None else int(state["episodes_done"])
    wall_before = 0.0 if state is None else float(state["wall_time"])
    prev_curves = None if state is None else state["curves"]
    remaining = config.episodes - episodes_done
    B = len(config.seeds)
    trainer: LLRActorCriticTrainer | None = None
    log = None
    if remaining > 0:
        log = _run_logger(config, out_dir, state, logger, logger_name, logger_group, log_dir)
        common = dict(episodes=remaining, progress_bar=progress, dtype=getattr(torch, config.dtype))
        if config.stop_when_converged:
            # A resumed run's evaluator holds the whole curve, so the rule sees all of it.
            common["stop_rule"] = converged_rule(config.threshold)
        if config.env == PLANT:
            trainer = make_trainer(
                config.preset(), B, list(config.seeds), setting=config.setting, **common
            )
        else:
            # The env's start states come from its seed; a resumed run skips the episodes
            # already played, so it sees the same starts as an uninterrupted one.
            trainer = make_env_trainer(
                config.preset(),
                config.env,
                list(config.seeds),
                env_seed=config.seeds[0],
                skip_episodes=episodes_done,
                **common,
            )
        if state is not None:
            trainer.load_learning_state(state)
        t0 = time.time()

        def save() -> None:
            hook = trainer.planner_hook
            if log is not None:
                e = trainer.evaluator.episodes
                log.episode(e, trainer.evaluator.curves[:, -1], hook and hook.planner)
            atomic_torch_save(
                {
                    "episodes_done": trainer.evaluator.episodes,
                    **trainer.learning_state(),
                    "wall_time": wall_before + time.time() - t0,
                    "config": config.to_dict(),
                    "logger": None if log is None else log.state_dict(),
                },
                ckpt_path,
            )
            _test_exit_after_checkpoint()
            if on_episode is not None:
                on_episode(trainer.evaluator.episodes)

        _CheckpointHook(save).register(trainer)
        trainer.train()
        curves = trainer.evaluator.curves
        wall = wall_before + time.time() - t0
    else:
        curves, wall = prev_curves, wall_before
    planning = None
    if trainer is not None and trainer.planner_hook is not None:
        p = trainer.planner_hook.planner
        planning = {
            "updates": p.updates,
            "skipped": p.skipped.tolist(),
            "restarts": p.restarts.tolist(),
        }
    elif state is not None and state.get("planner") is not None:
        p = state["planner"]["planner"]
        updates = p["updates"] if "updates" in p else p["_extra_state"]["updates"]
        planning = {
            "updates": updates,
            "skipped": p["skipped"].tolist(),
            "restarts": p["restarts"].tolist(),
        }
    summary = write_results(out_dir, config, curves, wall, planning)
    if log is not None:
        log.summary(summary)
        log.logger.close()
    return summary


def _load_checkpoint(ckpt_path: str, config: RunConfig) -> dict | None:
    """The run's checkpoint, or None if absent, corrupt or of another configuration (then a
    warning names the file: the run starts again)."""
    if not os.path.exists(ckpt_path):
        return None
    try:
        # weights_only: the file may come from storage others write to, and nothing read
        # back from it may run code (tensors, numbers, strings and containers only).
        state = torch.load(ckpt_path, weights_only=True)
        if state["config"] != config.to_dict():
            raise ValueError("it holds another configuration")
    except Exception as err:  # a corrupt checkpoint is recomputed, never used
        warnings.warn(
            f"ignoring checkpoint {ckpt_path!r} ({type(err).__name__}: {_first_line(err)}); "
            "the run starts again",
            stacklevel=3,
        )
        return None
    return state


def _run_logger(
    config: RunConfig,
    out_dir: str,
    state: dict | None,
    logger: str | None,
    name: str,
    group: str | None,
    log_dir: str | None,
) -> EpisodeLogger | None:
    """The run's episode logger (None without ``logger``); a resumed run continues its logger
    run (the logger's state is in the checkpoint)."""
    if logger is None:
        return None
    log_state = None if state is None else state.get("logger")
    log = EpisodeLogger(make_logger(logger, log_dir or out_dir, name, group=group, state=log_state))
    if log_state is None:
        log.hparams(config.to_dict())
    return log


def _run_deep(
    config: RunConfig,
    out_dir: str,
    ckpt_path: str,
    state: dict | None,
    on_episode: Callable[[int], None] | None,
    log: EpisodeLogger | None,
) -> dict:
    """``run`` for torchrl's deep baselines: the learners one after another (each one process-
    wide seeded agent; :func:`~dynamlac_torch.baselines.run_learner`), a checkpoint after every
    learning episode holding the finished learners' curves and the current learner's full
    training state (networks, optimisers, replay buffer, generator)."""
    from ..baselines import run_learner

    E = config.episodes
    params = config.preset()
    u_max = SETTINGS[config.setting]["u_max"]
    curves: list[list[float]] = [] if state is None else [list(c) for c in state["finished"]]
    walls: list[float] = [] if state is None else list(state["learner_wall_s"])
    current = None if state is None else state["current"]
    for b in range(len(curves), len(config.seeds)):
        wall_before = 0.0 if current is None else float(current["wall_time"])
        t0 = time.time()

        def save(e: int, ret: float, snapshot, b=b, wall_before=wall_before, t0=t0) -> None:
            wall = wall_before + time.time() - t0
            if log is not None:
                log.learner_episode(b, e, ret)
            atomic_torch_save(
                {
                    "finished": curves,
                    "learner_wall_s": walls,
                    "current": {**snapshot(), "wall_time": wall},
                    "config": config.to_dict(),
                    "logger": None if log is None else log.state_dict(),
                },
                ckpt_path,
            )
            _test_exit_after_checkpoint()
            if on_episode is not None:
                on_episode(b * E + e)

        curve = run_learner(
            config.algorithm,
            params,
            u_max=u_max,
            seed=config.seeds[b],
            episodes=E,
            state=current,
            on_episode=save,
        )
        curves.append(curve)
        walls.append(wall_before + time.time() - t0)
        current = None
    summary = write_results(
        out_dir,
        config,
        torch.tensor(curves, dtype=torch.float64),
        sum(walls),
        extra={"learner_wall_s": walls},
    )
    if log is not None:
        log.summary(summary)
        log.logger.close()
    return summary


def write_results(
    out_dir: str,
    config: RunConfig,
    curves: torch.Tensor,
    wall_time_s: float,
    planning: dict | None = None,
    shards: int | None = None,
    extra: dict | None = None,
) -> dict:
    """Write a finished run's ``curves.csv`` and then its ``summary.json`` (the summary last, so a
    half-written run is never taken for a finished one); returns the summary. ``shards``: the
    number of shards a merged cell was run in (recorded; absent for an unsharded run);
    ``extra``: further summary fields (the torchrl baselines' ``learner_wall_s``)."""
    summary = {
        "config": config.to_dict(),
        "episodes_done": int(curves.shape[1]),
        "finished": True,
        "wall_time_s": wall_time_s,
    }
    summary.update(summarize_curves(curves, config))
    if planning is not None:
        summary["planning"] = planning
    if shards is not None:
        summary["shards"] = shards
    if extra:
        summary.update(extra)
    text = curves_csv(curves, config.seeds)
    summary["curves_sha256"] = hashlib.sha256(text.encode()).hexdigest()
    atomic_write_text(os.path.join(out_dir, "curves.csv"), text)
    atomic_write_text(os.path.join(out_dir, "summary.json"), json.dumps(summary, indent=2) + "\n")
    return summary


def curves_csv(curves: torch.Tensor, seeds: Sequence[int]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["learner", "seed", "episode", "return"])
    for b, seed in enumerate(seeds):
        for e, r in enumerate(curves[b].tolist(), start=1):
            w.writerow([b, seed, e, repr(float(r))])
    return buf.getvalue()


def read_curves(out_dir: str) -> torch.Tensor:
    """Learning curves [B, E] from ``curves.csv``."""
    rows: dict[int, list[float]] = {}
    with open(os.path.join(out_dir, "curves.csv")) as f:
        for row in csv.DictReader(f):
            rows.setdefault(int(row["learner"]), []).append(float(row["return"]))
    return torch.tensor([rows[b] for b in sorted(rows)], dtype=torch.float64)
