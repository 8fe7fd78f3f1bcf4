"""Parameters of the learners and the Dyna planner, and the paper's Table I presets (spec §11).

The four algorithms are two switches — the actor rule (``"sac"`` or ``"mlac"``) and the planner
(off, or P planning iterations per control step) — so a preset is a rule, a
:class:`LearnerParams` and an optional :class:`PlannerParams`.

Naming: this package's SAC is the *standard* actor-critic of the paper, not TorchRL's Soft
Actor-Critic; names that TorchRL users see elsewhere (config nodes) say ``standard_ac``.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field, replace

from ._validation import (
    check_choice,
    check_int,
    check_nonnegative,
    check_positive,
    check_unit_interval,
)

__all__ = [
    "DYNA_MLAC",
    "DYNA_SAC",
    "MLAC",
    "PRESETS",
    "SAC",
    "AlgorithmPreset",
    "LearnerParams",
    "PlannerParams",
    "get_preset",
    "reference_preset",
]

#: the actor rules (spec §7.3, §7.4)
ACTOR_RULES = ("sac", "mlac")
RULES = ACTOR_RULES  # the name before 0.2
MLAC_VARIANTS = ("costa", "grondman")
ACTOR_INSERTS = ("executed", "paper")
SEARCHES = ("exact", "reference_tree")
ACTION_TIMINGS = ("after_planning", "before_planning")


@dataclass(frozen=True)
class LearnerParams:
    """Actor, critic and process-model parameters (defaults: Table I, SAC column)."""

    actor_memory: int = 2000
    """Actor LLR capacity N_a."""
    actor_k: int = 10
    """Actor neighbours k_a."""
    actor_lr: float = 0.03
    """Actor step size α_a (V per unit of δ·ε for SAC, per unit of g for MLAC)."""
    critic_memory: int = 2000
    """Critic LLR capacity N_c."""
    critic_k: int = 20
    """Critic neighbours k_c."""
    critic_lr: float = 0.2
    """Critic step size α_c (0.2 SAC / Dyna-SAC, 0.3 MLAC / Dyna-MLAC)."""
    critic_bounds: tuple[float, float] = (-3000.0, 0.0)
    """Clamp applied to critic outputs on updates only (never on queries)."""
    gamma: float = 0.97
    """Discount γ."""
    lambda_: float = 0.65
    """Trace decay λ."""
    sigma: float = 1.0
    """Exploration standard deviation σ, V (every real step, no decay)."""
    model_memory: int = 100
    """Process-model LLR capacity N_m."""
    model_k: int = 10
    """Process-model neighbours k_m (the reference drivers used 9 for MLAC and Dyna-SAC)."""
    model_bandwidth_offset: float = 0.01
    """Gaussian bandwidth h = max neighbour distance + this (normalised units)."""
    angle_period: float = 20.0
    """Π: the angle period in normalised units (2π rad)."""
    cross_limit: float = 10.0
    """L: an angle jump larger than this is a seam crossing (normalised units)."""
    seam_margin: float = 0.5
    """τ: samples this close to the seam are duplicated one period away."""
    ridge: float = 1e-6
    """Ridge λ on all n+1 coefficients of every local fit."""
    min_samples_factor: int = 4
    """A memory answers only when it holds more than factor·n samples."""
    smoothing: str = "simultaneous"
    """Neighbour smoothing on insertion: "simultaneous" or "sequential" (the reference order)."""
    smoothing_solver: str = "loop"
    """How "sequential" smoothing is computed: "loop" (default: k refits in turn) or
    "triangular" (one batched fit and a triangular solve; equal up to rounding, faster).
    Simultaneous smoothing is unaffected."""
    state_scale: tuple[float, ...] = (math.pi / 10, math.pi)
    """s_n = s / state_scale (rad and rad/s per normalised unit)."""
    mlac_variant: str = "costa"
    """MLAC gradient: "costa" (paper eq. (8), default) or "grondman" (Grondman et al. 2012)."""
    grondman_saturation: float = 0.92
    """Grondman variant: g ← 0 when abs(π(s)) > this·u_max."""
    actor_insert: str = "executed"
    """Actor write: "executed" (reference: store the explored action, then +Δ) or "paper"."""
    reference_episode_end: bool = False
    """Restore the reference's last transition of an episode (s' = s, no planning after it)."""
    search: str = "exact"
    """Actor and critic neighbour search: "exact" (default) or "reference_tree" (the reference's
    stale kd-tree, see :class:`~dynamlac_torch.llr.LLR`). The process model is always exact."""
    tree_rebuild_every: int = 5
    """Stored samples between the stale tree's snapshots (``search="reference_tree"`` only)."""
    action_timing: str = "after_planning"
    """When a_{t+1} is chosen: "after_planning" (default, spec §8) or "before_planning" (the
    reference's Dyna-MLAC: π(s_{t+1}) + ε right after the real update, before planning)."""

    def __post_init__(self) -> None:
        for name in ("critic_bounds", "state_scale"):  # lists from a config file → tuples
            object.__setattr__(self, name, tuple(getattr(self, name)))
        for name in ("actor_memory", "critic_memory", "model_memory"):
            check_int(name, getattr(self, name), 2)
        check_int("actor_k", self.actor_k, 2, self.actor_memory)
        check_int("critic_k", self.critic_k, 2, self.critic_memory)
        check_int("model_k", self.model_k, 2, self.model_memory)
        for name in ("actor_lr", "critic_lr", "sigma", "ridge"):
            check_nonnegative(name, getattr(self, name))
        check_unit_interval("gamma", self.gamma)
        check_unit_interval("lambda_", self.lambda_)
        lo, hi = self.critic_bounds
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(
                f"critic_bounds must be finite with low < high, got {self.critic_bounds}"
            )
        check_positive("model_bandwidth_offset", self.model_bandwidth_offset)
        check_positive("angle_period", self.angle_period)
        check_positive("cross_limit", self.cross_limit)
        check_nonnegative("seam_margin", self.seam_margin)
        check_int("min_samples_factor", self.min_samples_factor, 0)
        check_choice("smoothing", self.smoothing, ("simultaneous", "sequential"))
        check_choice("smoothing_solver", self.smoothing_solver, ("loop", "triangular"))
        if len(self.state_scale) < 1:
            raise ValueError("state_scale must have one entry per observation dimension")
        for i, s in enumerate(self.state_scale):
            check_positive(f"state_scale[{i}]", s)
        check_choice("mlac_variant", self.mlac_variant, MLAC_VARIANTS)
        check_unit_interval("grondman_saturation", self.grondman_saturation)
        check_choice("actor_insert", self.actor_insert, ACTOR_INSERTS)
        check_choice("search", self.search, SEARCHES)
        check_int("tree_rebuild_every", self.tree_rebuild_every, 1)
        check_choice("action_timing", self.action_timing, ACTION_TIMINGS)


@dataclass(frozen=True)
class PlannerParams:
    """Dyna planning parameters (spec §9). ``None`` step sizes mean "same as the real ones"."""

    planning_steps: int = 64
    """P: planning iterations per control step (any integer ≥ 1; skipped ones count)."""
    sim_actor_lr: float | None = None
    """α_sa (default α_a)."""
    sim_critic_lr: float | None = None
    """α_sc (default α_c)."""
    sim_gamma: float | None = None
    """γ_s (default γ)."""
    sim_sigma: float | None = None
    """σ on planning iterations (default σ)."""
    rollout_max_steps: int = 100
    """Restart a simulated rollout after this many steps."""
    trust_var_fraction: float = 0.01
    """range_d = (observation range_d / state_scale_d)·fraction."""
    trust_mean_distance_limit: float = 0.65
    """Trusted only if mean neighbour distance / k_eff ≤ this."""
    planning_reward_on_next_state: bool = False
    """False (reference): r̄ on the current simulated state; True: on the predicted next state."""

    def __post_init__(self) -> None:
        check_int("planning_steps", self.planning_steps, 1)
        for name in ("sim_actor_lr", "sim_critic_lr", "sim_sigma"):
            if getattr(self, name) is not None:
                check_nonnegative(name, getattr(self, name))
        if self.sim_gamma is not None:
            check_unit_interval("sim_gamma", self.sim_gamma)
        check_int("rollout_max_steps", self.rollout_max_steps, 1)
        check_positive("trust_var_fraction", self.trust_var_fraction)
        check_positive("trust_mean_distance_limit", self.trust_mean_distance_limit)


@dataclass(frozen=True)
class AlgorithmPreset:
    """One of the paper's four algorithms: an actor rule, learner parameters, optional planner."""

    name: str
    rule: str
    learner: LearnerParams = field(default_factory=LearnerParams)
    planner: PlannerParams | None = None

    def __post_init__(self) -> None:
        check_choice("rule", self.rule, ACTOR_RULES)

    @property
    def uses_model(self) -> bool:
        """MLAC needs the model for its gradient, every Dyna variant for its rollouts."""
        return self.rule == "mlac" or self.planner is not None

    def with_planning_steps(self, planning_steps: int) -> AlgorithmPreset:
        """The same preset with P planning iterations per control step."""
        if self.planner is None:
            raise ValueError(f"{self.name} has no planner; planning_steps applies to Dyna only")
        return replace(self, planner=replace(self.planner, planning_steps=planning_steps))


#: Table I, SAC: α_a 0.03, actor 2000/10, α_c 0.2, critic 2000/20.
SAC = AlgorithmPreset("sac", "sac", LearnerParams(critic_lr=0.2))
#: Table I, MLAC: as SAC with α_c 0.3 and a process model 100/10.
MLAC = AlgorithmPreset("mlac", "mlac", LearnerParams(critic_lr=0.3))
#: Table I, Dyna-SAC: the SAC rule plus P planning iterations per control step.
DYNA_SAC = AlgorithmPreset("dyna_sac", "sac", LearnerParams(critic_lr=0.2), PlannerParams())
#: Table I, Dyna-MLAC: the MLAC rule plus P planning iterations per control step.
DYNA_MLAC = AlgorithmPreset("dyna_mlac", "mlac", LearnerParams(critic_lr=0.3), PlannerParams())

PRESETS: dict[str, AlgorithmPreset] = {p.name: p for p in (SAC, MLAC, DYNA_SAC, DYNA_MLAC)}
_ALIASES = {"standard_ac": "sac", "dyna_standard_ac": "dyna_sac"}


def get_preset(name: str) -> AlgorithmPreset:
    """Look up a preset by name: ``sac`` (alias ``standard_ac``), ``mlac``, ``dyna_sac``,
    ``dyna_mlac``; dashes are accepted for underscores."""
    key = name.replace("-", "_").lower()
    key = _ALIASES.get(key, key)
    if key not in PRESETS:
        raise ValueError(
            f"algorithm must be one of {sorted(PRESETS) + sorted(_ALIASES)}, got {name!r}"
        )
    return PRESETS[key]


def _single(x: float) -> float:
    """``x`` rounded to single precision, as the reference stored γ, λ and σ
    (0.97 → 0.9700000286)."""
    return struct.unpack("f", struct.pack("f", x))[0]


#: Named parameter sets (``RunConfig.param_set``, ``dynamlac train --params``): ``table1``, the
#: paper's Table I (the default), and ``fig2b_files``, the rates the authors' ±3 V result files
#: were made with (:func:`fig2b_files_preset`).
PARAM_SETS = ("table1", "fig2b_files")

#: (α_a, α_c) of the authors' ±3 V result files per algorithm (spec §14.4).
FIG2B_FILES_RATES = {
    "sac": (0.005, 0.1),
    "mlac": (0.02, 0.1),
    "dyna_sac": (0.03, 0.1),
    "dyna_mlac": (0.03, 0.1),
}


def fig2b_files_preset(preset: AlgorithmPreset) -> AlgorithmPreset:
    """``preset`` with the learning rates the authors' ±3 V (Fig. 2b) result files were made
    with, which differ from Table I (spec §14.4): SAC α_a 0.005 / α_c 0.1, MLAC 0.02 / 0.1,
    Dyna-SAC and Dyna-MLAC 0.03 / 0.1 with the simulated rates halved (0.015 / 0.05), and a
    process-model k of 9 wherever a model is used."""
    actor_lr, critic_lr = FIG2B_FILES_RATES[preset.name]
    changes: dict = dict(actor_lr=actor_lr, critic_lr=critic_lr)
    if preset.uses_model:
        changes["model_k"] = 9
    planner = preset.planner
    if planner is not None:
        planner = replace(planner, sim_actor_lr=actor_lr / 2, sim_critic_lr=critic_lr / 2)
    return replace(preset, learner=replace(preset.learner, **changes), planner=planner)


def param_set_preset(preset: AlgorithmPreset, param_set: str) -> AlgorithmPreset:
    """``preset`` under the named parameter set of :data:`PARAM_SETS`."""
    check_choice("param_set", param_set, PARAM_SETS)
    return preset if param_set == "table1" else fig2b_files_preset(preset)


def reference_preset(preset: AlgorithmPreset) -> AlgorithmPreset:
    """``preset`` with every artefact of the authors' code that the package can replay switched
    on at once (``reference_mode``; spec §15, docs/implementation.rst):

    * the reference's episode end (``reference_episode_end=True``, spec §10);
    * in-place neighbour smoothing (``smoothing="sequential"``);
    * the drivers' process-model k: 9 for MLAC and Dyna-SAC, 10 for Dyna-MLAC;
    * γ, λ and σ rounded to single precision;
    * Dyna-SAC: the stale kd-tree for actor and critic, rebuilt after every 5th stored sample
      (its drivers; Dyna-MLAC rebuilt on every insert, which is exact search);
    * Dyna-MLAC: a_{t+1} chosen before planning (``action_timing="before_planning"``).

    Not replayed: the model's mean-distance bug and the unguarded variance denominator (the
    trust test passes in 99.8 % of updates either way), and the reference's unseeded stream.
    """
    lp = preset.learner
    changes = dict(
        reference_episode_end=True,
        smoothing="sequential",
        model_k=10 if preset.name == "dyna_mlac" else 9,
        gamma=_single(lp.gamma),
        lambda_=_single(lp.lambda_),
        sigma=_single(lp.sigma),
    )
    if preset.name == "dyna_sac":
        changes.update(search="reference_tree", tree_rebuild_every=5)
    if preset.name == "dyna_mlac":
        changes.update(action_timing="before_planning")
    return replace(preset, learner=replace(lp, **changes))
