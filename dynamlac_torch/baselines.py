"""TorchRL's own deep actor-critics on the paper's plant: the head-to-head baselines.

Two agents built only from torchrl's parts, for comparing the paper's LLR learners against what
torchrl already ships (docs/comparison.rst):

* ``torchrl_soft_ac`` — **soft** actor-critic (Haarnoja et al. 2018): a
  :class:`~torchrl.modules.ProbabilisticActor` with a :class:`~torchrl.modules.TanhNormal`
  bounded to ±u_max, two Q-networks and an entropy temperature, trained by
  :class:`~torchrl.objectives.SACLoss`. It is *not* the paper's "SAC" (standard actor-critic,
  ``sac``): torchrl's ``SAC`` names mean soft actor-critic.
* ``torchrl_td3`` — TD3 (Fujimoto et al. 2018): a deterministic actor squashed by
  :class:`~torchrl.modules.TanhModule`, Gaussian exploration by
  :class:`~torchrl.modules.AdditiveGaussianModule`, two Q-networks, target-policy smoothing and
  delayed actor updates, trained by :class:`~torchrl.objectives.TD3Loss`.

Both use :meth:`~torchrl.objectives.LossModule.make_value_estimator` (one-step TD targets),
:class:`~torchrl.objectives.SoftUpdate` target networks and a
:class:`~torchrl.data.TensorDictReplayBuffer` on a :class:`~torchrl.data.LazyTensorStorage`.
The defaults are torchrl's published settings for low-dimensional continuous control
(``sota-implementations/sac`` and ``td3``: MLP 256×256 with ReLU, Adam 3e-4, batch 256, one
update per environment step, L2 critic loss, Polyak 0.995, TD3's policy noise 0.2 / clip 0.5 /
exploration σ 0.1 / actor delay 2). Those noise scales are for actions in [−1, 1]; here they
are fractions of u_max, so they mean the same on the ±1.5 V and ±3 V plants.

The one thing added in front of torchrl's MLPs is the observation encoding: the angle θ enters
as (cos θ, sin θ) and θ̇ divided by the env's declared velocity bound, because the pendulum
starts hanging at θ = π, exactly where the wrapped angle jumps from π to −π (an MLP fed raw θ
would see the start state at two far-apart inputs). ``features="raw"`` feeds (θ, θ̇) as they are.

Networks are float32. Everything random (initial weights, exploration, replay sampling, TD3's
target noise) draws from torch's global generator, which :func:`run_learner` seeds with the
learner's seed; a learner is reproducible on CPU and independent of the others.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from typing import Any

import torch
from tensordict import TensorDict
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import (
    MLP,
    AdditiveGaussianModule,
    ProbabilisticActor,
    TanhModule,
    TanhNormal,
    ValueOperator,
)
from torchrl.objectives import SACLoss, SoftUpdate, TD3Loss

from ._validation import check_choice, check_int, check_positive
from .envs import PendulumSwingUpEnv

__all__ = [
    "DEEP_ALGORITHMS",
    "DeepActorCritic",
    "DeepRLParams",
    "ObservationFeatures",
    "QNetwork",
    "canonical_deep_algorithm",
    "greedy_return",
    "run_learner",
]

#: The torchrl baselines and what they are (the names say they are torchrl's, not the paper's).
DEEP_ALGORITHMS = {
    "torchrl_soft_ac": "torchrl's soft actor-critic (SACLoss, TanhNormal actor, two Q-nets)",
    "torchrl_td3": "torchrl's TD3 (TD3Loss, TanhModule actor + AdditiveGaussianModule, two Q-nets)",
}


def canonical_deep_algorithm(name: str) -> str | None:
    """``torchrl_soft_ac`` / ``torchrl_td3`` for any spelling with dashes, else None."""
    key = name.replace("-", "_").lower()
    return key if key in DEEP_ALGORITHMS else None


@dataclass(frozen=True)
class DeepRLParams:
    """Hyper-parameters of the torchrl baselines (defaults: torchrl's published settings).

    Attributes:
        gamma: discount γ in (0, 1).
        updates_per_step: gradient updates per collected environment step (UTD ratio, ≥ 1);
            applied after each collected episode, as torchrl's scripts do per collected batch.
        warmup_frames: initial frames collected with uniformly random actions before any update
            (the Collector's ``init_random_frames``; ≥ 0).
        hidden: hidden-layer widths of every MLP.
        lr: Adam learning rate of the actor, the critics and (soft-AC) the temperature.
        adam_eps: Adam's ε (None: torchrl's per-algorithm value, 1e-8 soft-AC, 1e-4 TD3).
        batch_size: transitions per update, sampled uniformly with replacement.
        buffer_size: replay capacity in transitions (≥ batch_size is not required: sampling is
            with replacement).
        polyak: target-network Polyak factor (``SoftUpdate(eps=polyak)``), in [0, 1).
        loss_function: critic loss, ``l2``, ``l1`` or ``smooth_l1``.
        alpha_init: soft-AC's initial entropy temperature (> 0; tuned to target entropy −1).
        scale_lb: soft-AC's lower bound of the Gaussian scale before the tanh.
        exploration_sigma: TD3's exploration noise σ, as a fraction of u_max.
        policy_noise: TD3's target-policy noise σ, as a fraction of u_max.
        noise_clip: TD3's target-policy noise clip, as a fraction of u_max.
        policy_delay: TD3's critic updates per actor (and target) update (≥ 1).
        features: ``trig`` (cos θ, sin θ, θ̇ / bound) or ``raw`` (θ, θ̇).
    """

    gamma: float = 0.99
    updates_per_step: int = 1
    warmup_frames: int = 0
    hidden: tuple[int, ...] = (256, 256)
    lr: float = 3e-4
    adam_eps: float | None = None
    batch_size: int = 256
    buffer_size: int = 1_000_000
    polyak: float = 0.995
    loss_function: str = "l2"
    alpha_init: float = 1.0
    scale_lb: float = 0.1
    exploration_sigma: float = 0.1
    policy_noise: float = 0.2
    noise_clip: float = 0.5
    policy_delay: int = 2
    features: str = "trig"

    def __post_init__(self) -> None:
        if not (isinstance(self.gamma, (int, float)) and 0.0 < self.gamma < 1.0):
            raise ValueError(f"gamma must be in (0, 1), got {self.gamma!r}")
        check_int("updates_per_step", self.updates_per_step, 1)
        check_int("warmup_frames", self.warmup_frames, 0)
        hidden = tuple(self.hidden)
        if not hidden:
            raise ValueError("hidden must hold at least one layer width")
        for i, h in enumerate(hidden):
            check_int(f"hidden[{i}]", h, 1)
        object.__setattr__(self, "hidden", hidden)
        check_positive("lr", self.lr)
        if self.adam_eps is not None:
            check_positive("adam_eps", self.adam_eps)
        check_int("batch_size", self.batch_size, 1)
        check_int("buffer_size", self.buffer_size, 1)
        if not (isinstance(self.polyak, (int, float)) and 0.0 <= self.polyak < 1.0):
            raise ValueError(f"polyak must be in [0, 1), got {self.polyak!r}")
        check_choice("loss_function", self.loss_function, ("l2", "l1", "smooth_l1"))
        check_positive("alpha_init", self.alpha_init)
        check_positive("scale_lb", self.scale_lb)
        check_positive("exploration_sigma", self.exploration_sigma)
        check_positive("policy_noise", self.policy_noise)
        check_positive("noise_clip", self.noise_clip)
        check_int("policy_delay", self.policy_delay, 1)
        check_choice("features", self.features, ("trig", "raw"))

    @classmethod
    def with_overrides(cls, overrides: dict[str, Any]) -> DeepRLParams:
        """Defaults with ``overrides`` applied; an unknown name is a clear error."""
        known = {f.name for f in fields(cls)}
        unknown = set(overrides) - known
        if unknown:
            raise ValueError(
                f"overrides: unknown torchrl-baseline parameter(s) {sorted(unknown)}; "
                f"allowed: {sorted(known)}"
            )
        return cls(**overrides)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        return d


class ObservationFeatures(nn.Module):
    """The networks' encoding of an observation [..., 2] (θ rad, θ̇ rad/s): ``trig`` gives
    [..., 3] = (cos θ, sin θ, θ̇ / omega_bound), ``raw`` gives the observation unchanged."""

    def __init__(self, kind: str, omega_bound: float) -> None:
        super().__init__()
        self.kind = check_choice("features", kind, ("trig", "raw"))
        self.omega_bound = check_positive("omega_bound", omega_bound)

    @property
    def out_features(self) -> int:
        return 3 if self.kind == "trig" else 2

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        if self.kind == "raw":
            return observation
        theta, omega = observation[..., :1], observation[..., 1:2]
        return torch.cat([theta.cos(), theta.sin(), omega / self.omega_bound], dim=-1)


def _mlp(in_features: int, out_features: int, hidden: tuple[int, ...]) -> MLP:
    """torchrl's MLP with ReLU hidden layers of the given widths (torchrl's scripts' choice)."""
    return MLP(
        in_features=in_features,
        out_features=out_features,
        num_cells=list(hidden),
        activation_class=nn.ReLU,
    )


class QNetwork(nn.Module):
    """Q(s, a) [..., 1] from an observation [..., 2] and an action [..., 1] in volts (scaled by
    1/u_max so that both settings see actions in [−1, 1])."""

    def __init__(self, features: ObservationFeatures, hidden: tuple[int, ...], u_max: float):
        super().__init__()
        self.features = features
        self.u_max = u_max
        self.mlp = _mlp(features.out_features + 1, 1, hidden)

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.mlp(torch.cat([self.features(observation), action / self.u_max], dim=-1))


class DeepActorCritic(nn.Module):
    """One torchrl soft-AC or TD3 agent for the swing-up plant.

    Attributes:
        actor: the greedy policy (observation → action); deterministic under
            ``set_exploration_type(DETERMINISTIC)``.
        explore: the data-collection policy (soft-AC: the actor itself, sampling; TD3: actor +
            ``AdditiveGaussianModule``).
        loss: torchrl's ``SACLoss`` or ``TD3Loss`` (holds the target networks).
        target_updater: ``SoftUpdate`` of the loss's targets.
        optimizers: ``{"actor", "critic"[, "alpha"]}`` Adam optimisers.
        updates: gradient updates done (TD3: critic updates; the actor every ``policy_delay``).
    """

    def __init__(
        self,
        algorithm: str,
        params: DeepRLParams,
        env: PendulumSwingUpEnv,
    ) -> None:
        super().__init__()
        algo = canonical_deep_algorithm(algorithm)
        if algo is None:
            raise ValueError(
                f"algorithm must be one of {sorted(DEEP_ALGORITHMS)}, got {algorithm!r}"
            )
        self.algorithm = algo
        self.params = params
        u_max = float(env.u_max)
        spec = env.action_spec_unbatched
        features = ObservationFeatures(params.features, float(env.observation_high[1]))
        if algo == "torchrl_soft_ac":
            net = nn.Sequential(
                features,
                _mlp(features.out_features, 2, params.hidden),  # loc and scale
                NormalParamExtractor(scale_lb=params.scale_lb),
            )
            self.actor = ProbabilisticActor(
                TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"]),
                in_keys=["loc", "scale"],
                spec=spec,
                distribution_class=TanhNormal,
                distribution_kwargs={"low": -u_max, "high": u_max},
                default_interaction_type=ExplorationType.RANDOM,
                return_log_prob=False,
            )
            self.explore = self.actor
        else:
            net = nn.Sequential(features, _mlp(features.out_features, 1, params.hidden))
            self.actor = TensorDictSequential(
                TensorDictModule(net, in_keys=["observation"], out_keys=["param"]),
                TanhModule(in_keys=["param"], out_keys=["action"], spec=spec),
            )
            self.explore = TensorDictSequential(
                self.actor,
                AdditiveGaussianModule(
                    spec=spec,
                    sigma_init=1.0,
                    sigma_end=1.0,
                    mean=0.0,
                    std=params.exploration_sigma * u_max,
                ),
            )
        qvalue = ValueOperator(
            QNetwork(
                ObservationFeatures(params.features, features.omega_bound), params.hidden, u_max
            ),
            in_keys=["observation", "action"],
        )
        # Lazy layers are none here, but torchrl's scripts run the nets once on a fake batch so
        # that every parameter exists before the loss copies them; do the same.
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            td = env.fake_tensordict().reshape(-1)
            self.actor(td)
            qvalue(td)
        if algo == "torchrl_soft_ac":
            self.loss = SACLoss(
                self.actor,
                qvalue,
                num_qvalue_nets=2,
                loss_function=params.loss_function,
                alpha_init=params.alpha_init,
                action_spec=spec,
                delay_actor=False,
                delay_qvalue=True,
            )
        else:
            self.loss = TD3Loss(
                self.actor,
                qvalue,
                action_spec=spec,
                num_qvalue_nets=2,
                policy_noise=params.policy_noise * u_max,
                noise_clip=params.noise_clip * u_max,
                loss_function=params.loss_function,
                delay_actor=True,
                delay_qvalue=True,
            )
        self.loss.make_value_estimator(gamma=params.gamma)
        self.target_updater = SoftUpdate(self.loss, eps=params.polyak)
        eps = params.adam_eps
        if eps is None:
            eps = 1e-8 if algo == "torchrl_soft_ac" else 1e-4
        adam = dict(lr=params.lr, eps=eps)
        self.optimizers = {
            "actor": torch.optim.Adam(_params(self.loss.actor_network_params), **adam),
            "critic": torch.optim.Adam(_params(self.loss.qvalue_network_params), **adam),
        }
        if algo == "torchrl_soft_ac":
            self.optimizers["alpha"] = torch.optim.Adam([self.loss.log_alpha], **adam)
        self.updates = 0

    def update(self, sample: TensorDict) -> dict[str, float]:
        """One gradient update on ``sample`` [batch] of transitions; returns the losses."""
        if self.algorithm == "torchrl_soft_ac":
            out = self.loss(sample)
            total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
            for opt in self.optimizers.values():
                opt.zero_grad(set_to_none=True)
            total.backward()
            for opt in self.optimizers.values():
                opt.step()
            self.target_updater.step()
            losses = {
                k: float(out[k].detach()) for k in ("loss_actor", "loss_qvalue", "loss_alpha")
            }
        else:
            q_loss, _ = self.loss.value_loss(sample)
            self.optimizers["critic"].zero_grad(set_to_none=True)
            q_loss.backward()
            self.optimizers["critic"].step()
            losses = {"loss_qvalue": float(q_loss.detach())}
            if (self.updates + 1) % self.params.policy_delay == 0:
                a_loss, _ = self.loss.actor_loss(sample)
                self.optimizers["actor"].zero_grad(set_to_none=True)
                a_loss.backward()
                self.optimizers["actor"].step()
                self.target_updater.step()
                losses["loss_actor"] = float(a_loss.detach())
        self.updates += 1
        return losses

    def training_state(self) -> dict[str, Any]:
        """Networks (targets and temperature included), optimisers and the update count."""
        return {
            "loss": self.loss.state_dict(),
            "optimizers": {k: o.state_dict() for k, o in self.optimizers.items()},
            "updates": self.updates,
        }

    def load_training_state(self, state: dict[str, Any]) -> None:
        self.loss.load_state_dict(state["loss"])
        for k, o in self.optimizers.items():
            o.load_state_dict(state["optimizers"][k])
        self.updates = int(state["updates"])


def _params(td) -> list[torch.Tensor]:
    return list(td.flatten_keys().values())


def greedy_return(actor: nn.Module, env: PendulumSwingUpEnv) -> float:
    """Return of one greedy episode (``DETERMINISTIC`` exploration) from the env's start."""
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.rollout(env.max_steps, actor)
    return float(td["next", "reward"].sum())


def _buffer_contents(rb: TensorDictReplayBuffer) -> dict[str, torch.Tensor]:
    """The stored transitions as a flat dict of tensors (loadable with ``weights_only``)."""
    if len(rb) == 0:
        return {}
    # A copy: the slice is a view of the storage's whole preallocated capacity, which
    # torch.save would otherwise write out in full.
    return dict(rb[: len(rb)].clone().flatten_keys(".").items())


def _restore_buffer(rb: TensorDictReplayBuffer, contents: dict[str, torch.Tensor]) -> None:
    if contents:
        n = next(iter(contents.values())).shape[0]
        rb.extend(TensorDict(contents, batch_size=[n]).unflatten_keys("."))


def run_learner(
    algorithm: str,
    params: DeepRLParams,
    *,
    u_max: float,
    seed: int,
    episodes: int,
    state: dict[str, Any] | None = None,
    on_episode: Callable[[int, float, Callable[[], dict[str, Any]]], None] | None = None,
) -> list[float]:
    """Train one agent for ``episodes`` learning episodes of the plant (±``u_max`` V) and return
    its greedy-return curve (one greedy episode after each learning episode).

    Each learning episode is one batch of ``env.max_steps`` frames from torchrl's
    :class:`~torchrl.collectors.Collector` (exploring policy; uniformly random actions for the
    first ``warmup_frames``), stored in the replay buffer, followed by
    ``updates_per_step × frames`` gradient updates (none while still warming up).

    Args:
        state: a state from ``on_episode``'s snapshot to resume from (bit-identical to an
            uninterrupted run).
        on_episode: called after each episode with (episodes done, greedy return, snapshot),
            where ``snapshot()`` returns the full state to resume from.
    """
    check_int("episodes", episodes, 1)
    torch.manual_seed(seed)
    env = PendulumSwingUpEnv(1, u_max, dtype=torch.float32)
    eval_env = PendulumSwingUpEnv(1, u_max, dtype=torch.float32)
    agent = DeepActorCritic(algorithm, params, env)
    rb = TensorDictReplayBuffer(
        storage=LazyTensorStorage(params.buffer_size), batch_size=params.batch_size
    )
    curve: list[float] = []
    frames = 0
    if state is not None:
        agent.load_training_state(state["agent"])
        _restore_buffer(rb, state["buffer"])
        curve = [float(r) for r in state["curve"]]
        frames = int(state["frames"])
    done = len(curve)
    if done >= episodes:
        return curve[:episodes]
    steps = env.max_steps
    collector = Collector(
        env,
        agent.explore,
        frames_per_batch=steps,
        total_frames=(episodes - done) * steps,
        init_random_frames=max(0, params.warmup_frames - frames),
        auto_register_policy_transforms=False,
    )
    if state is not None:
        # After the Collector is built: building it runs the policy once on a fake batch
        # (drawing exploration noise), which the uninterrupted run did before its first episode.
        torch.set_rng_state(state["rng"])
    try:
        for batch in collector:
            # The collector's trajectory ids restart with every Collector (a resumed run builds
            # a new one) and no loss reads them: the buffer holds the transitions only.
            batch = batch.reshape(-1).exclude("collector")
            rb.extend(batch)
            frames += batch.numel()
            if frames > params.warmup_frames:
                for _ in range(params.updates_per_step * batch.numel()):
                    agent.update(rb.sample())
            curve.append(greedy_return(agent.actor, eval_env))
            if on_episode is not None:

                def snapshot(frames: int = frames) -> dict[str, Any]:
                    # Copies: the live tensors keep changing in place after this episode.
                    return {
                        "agent": copy.deepcopy(agent.training_state()),
                        "buffer": _buffer_contents(rb),
                        "curve": list(curve),
                        "frames": frames,
                        "rng": torch.get_rng_state(),
                    }

                on_episode(len(curve), curve[-1], snapshot)
            if len(curve) >= episodes:
                break
    finally:
        collector.shutdown()
    return curve
