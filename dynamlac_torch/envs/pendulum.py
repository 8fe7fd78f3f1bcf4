"""DC-motor pendulum swing-up (spec §3), batched over B independent pendulums.

Symbols (spec §1, §3):

* θ — angle from upright, rad; wrapped to [−π, π) after each control step (0 upright, ±π
  hanging);
* θ̇ — angular velocity, rad/s (never wrapped);
* u — motor voltage, V, clamped to [−u_max, u_max];
* θ̈ = (m·g·l·sin θ − (b + K²/R)·θ̇ + (K/R)·u) / J.

The physics is a set of pure tensor functions (:func:`pendulum_derivative`, :func:`rk4_step`,
:func:`swingup_reward`, :func:`wrap_angle`); :class:`PendulumSwingUpEnv` is a thin stateful
TorchRL wrapper around them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from .._validation import (
    check_finite_number,
    check_int,
    check_nonnegative,
    check_positive,
    check_tensor,
)

__all__ = [
    "PendulumConstants",
    "PendulumSwingUpEnv",
    "pendulum_derivative",
    "rk4_step",
    "swingup_reward",
    "wrap_angle",
]


@dataclass(frozen=True)
class PendulumConstants:
    """Physical constants of the DC-motor pendulum (spec §3.1).

    Attributes:
        J: inertia, kg·m² (> 0).
        m: mass, kg (> 0).
        g: gravity, m/s² (finite).
        l: axis to centre of mass, m (> 0).
        b: viscous damping, N·m·s (≥ 0).
        K: torque constant, N·m/A (≥ 0).
        R: rotor resistance, Ω (> 0).
    """

    J: float = 1.91e-4
    m: float = 0.055
    g: float = 9.81
    l: float = 0.042
    b: float = 3e-6
    K: float = 0.0536
    R: float = 9.5

    def __post_init__(self) -> None:
        for name in ("J", "m", "l", "R"):
            check_positive(name, getattr(self, name))
        for name in ("b", "K"):
            check_nonnegative(name, getattr(self, name))
        check_finite_number("g", self.g)


def wrap_angle(theta: torch.Tensor) -> torch.Tensor:
    """Wrap angles to [−π, π) with a floor modulo: ((θ + π) mod 2π) − π (spec §3.3)."""
    return torch.remainder(theta + math.pi, 2 * math.pi) - math.pi


def pendulum_derivative(state: torch.Tensor, u: torch.Tensor, c: PendulumConstants) -> torch.Tensor:
    """Time derivative of (θ, θ̇).

    Args:
        state: [..., 2] (θ rad, θ̇ rad/s).
        u: [..., 1] volts (already clamped).
        c: plant constants.

    Returns:
        [..., 2] (θ̇ rad/s, θ̈ rad/s²).
    """
    theta, omega = state[..., 0:1], state[..., 1:2]
    acc = (
        c.m * c.g * c.l * torch.sin(theta) - (c.b + c.K**2 / c.R) * omega + (c.K / c.R) * u
    ) / c.J
    return torch.cat([omega, acc], dim=-1)


def rk4_step(
    state: torch.Tensor, u: torch.Tensor, c: PendulumConstants, dt: float, substeps: int
) -> torch.Tensor:
    """One control period of classical RK4 with ``substeps`` equal sub-steps, u held (ZOH).

    Args:
        state: [..., 2] (θ, θ̇) at the start of the period.
        u: [..., 1] volts, held over the period.
        c: plant constants.
        dt: control period, s.
        substeps: RK4 sub-steps per period.

    Returns:
        [..., 2] the state after ``dt``; θ is **not** wrapped (see :func:`wrap_angle`).
    """
    h = dt / substeps
    x = state
    for _ in range(substeps):
        k1 = pendulum_derivative(x, u, c)
        k2 = pendulum_derivative(x + 0.5 * h * k1, u, c)
        k3 = pendulum_derivative(x + 0.5 * h * k2, u, c)
        k4 = pendulum_derivative(x + h * k3, u, c)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def swingup_reward(
    next_state: torch.Tensor,
    u: torch.Tensor,
    weights: tuple[float, float, float] = (5.0, 0.1, 1.0),
) -> torch.Tensor:
    """r = −w_θ·θ'² − w_θ̇·θ̇'² − w_u·u² on the next (wrapped) state (spec §3.5).

    Args:
        next_state: [..., 2] (θ' rad in [−π, π), θ̇' rad/s).
        u: [..., 1] the clamped applied voltage, V.
        weights: (w_θ, w_θ̇, w_u).

    Returns:
        [..., 1] reward.
    """
    w_th, w_om, w_u = weights
    return -w_th * next_state[..., 0:1] ** 2 - w_om * next_state[..., 1:2] ** 2 - w_u * u**2


class PendulumSwingUpEnv(EnvBase):
    """B independent DC-motor pendulums that start hanging and must swing up (spec §3).

    Keys: ``observation`` [B, 2] (θ rad in [−π, π), θ̇ rad/s), ``action`` [B, 1] volts,
    ``reward`` [B, 1], ``done`` / ``terminated`` / ``truncated`` [B, 1] bool.
    Episodes are truncated (never terminated) after ``max_steps`` control steps.
    Actions beyond ±``u_max`` are clamped to the bound: it is the physical voltage limit of the
    motor, and the clamped value is the one that enters the reward. The env is deterministic.

    Args:
        num_envs: B ≥ 1.
        u_max: voltage bound, V (> 0); 3.0 "normal", 1.5 "hard".
        dt: control period, s (> 0).
        substeps: RK4 sub-steps per control period (≥ 1).
        max_steps: control steps per episode (≥ 1).
        reward_weights: (w_θ, w_θ̇, w_u) ≥ 0.
        start_state: internal start (θ, θ̇); default hanging at rest (π, 0).
        dtype: float dtype of observations, actions and rewards: ``torch.float64`` (default) or
            ``torch.float32`` (or their names, as a Hydra config gives them).
        device: torch device.
        seed: recorded only (the env draws no random numbers).
        **constants: plant constants ``J, m, g, l, b, K, R`` (see :class:`PendulumConstants`).
    """

    #: Declared observation ranges (informative, not clamps; used by the Dyna trust test).
    observation_low = (-math.pi, -12 * math.pi)
    observation_high = (math.pi, 12 * math.pi)

    def __init__(
        self,
        num_envs: int = 1,
        u_max: float = 3.0,
        *,
        dt: float = 0.03,
        substeps: int = 10,
        max_steps: int = 100,
        reward_weights: tuple[float, float, float] = (5.0, 0.1, 1.0),
        start_state: tuple[float, float] = (math.pi, 0.0),
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
        seed: int | None = None,
        **constants: float,
    ) -> None:
        check_int("num_envs", num_envs, 1)
        self.u_max = check_positive("u_max", u_max)
        self.dt = check_positive("dt", dt)
        self.substeps = check_int("substeps", substeps, 1)
        self.max_steps = check_int("max_steps", max_steps, 1)
        if len(reward_weights) != 3:
            raise ValueError(f"reward_weights must have 3 entries, got {len(reward_weights)}")
        self.reward_weights = tuple(
            check_nonnegative(f"reward_weights[{i}]", w) for i, w in enumerate(reward_weights)
        )
        if len(start_state) != 2:
            raise ValueError(f"start_state must have 2 entries (θ, θ̇), got {len(start_state)}")
        start_state = tuple(check_finite_number("start_state", v) for v in start_state)
        if isinstance(dtype, str) and dtype in ("float32", "float64"):
            dtype = getattr(torch, dtype)
        if dtype not in (torch.float32, torch.float64):
            raise TypeError(f"dtype must be torch.float32 or torch.float64, got {dtype}")
        unknown = set(constants) - set(PendulumConstants.__dataclass_fields__)
        if unknown:
            raise TypeError(
                f"unknown plant constant(s) {sorted(unknown)}; allowed: J, m, g, l, b, K, R"
            )
        self.constants = PendulumConstants(**constants)
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.dtype = dtype
        bs = self.batch_size
        self.observation_spec = Composite(
            observation=Unbounded((*bs, 2), dtype=dtype, device=self.device), shape=bs
        )
        self.action_spec = Bounded(
            -self.u_max, self.u_max, (*bs, 1), dtype=dtype, device=self.device
        )
        self.reward_spec = Unbounded((*bs, 1), dtype=dtype, device=self.device)
        flag = Categorical(2, (*bs, 1), dtype=torch.bool, device=self.device)
        self.done_spec = Composite(
            done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=bs
        )
        self._start = torch.tensor(start_state, dtype=dtype, device=self.device)
        self._state = self._start.expand(*bs, 2).clone()
        self._steps = torch.zeros(bs, dtype=torch.int64, device=self.device)
        self._seed = seed
        if seed is not None:
            self.set_seed(seed)

    # -- presets -------------------------------------------------------------------------------
    @classmethod
    def normal(cls, num_envs: int = 1, **kwargs) -> PendulumSwingUpEnv:
        """±3 V setting (Fig. 2b, Fig. 3)."""
        return cls(num_envs, 3.0, **kwargs)

    @classmethod
    def hard(cls, num_envs: int = 1, **kwargs) -> PendulumSwingUpEnv:
        """±1.5 V setting (Fig. 2a)."""
        return cls(num_envs, 1.5, **kwargs)

    @property
    def state(self) -> torch.Tensor:
        """Internal state [B, 2] (θ wrapped, θ̇); a copy."""
        return self._state.clone()

    # -- EnvBase API ---------------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.batch_size)
        start = self._start.expand(*self.batch_size, 2)
        if mask is None:
            self._state = start.clone()
            self._steps.zero_()
        else:
            self._state = torch.where(mask[:, None], start, self._state)
            self._steps = torch.where(mask, torch.zeros_like(self._steps), self._steps)
        obs = torch.stack([wrap_angle(self._state[:, 0]), self._state[:, 1]], dim=-1)
        zeros = torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device)
        return TensorDict(
            {
                "observation": obs,
                "done": zeros,
                "terminated": zeros.clone(),
                "truncated": zeros.clone(),
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action")
        check_tensor("action", action, shape=(*self.batch_size, 1), dtype=self.dtype)
        u = action.clamp(-self.u_max, self.u_max)
        nxt = rk4_step(self._state, u, self.constants, self.dt, self.substeps)
        nxt = torch.stack([wrap_angle(nxt[:, 0]), nxt[:, 1]], dim=-1)
        self._state = nxt
        self._steps = self._steps + 1
        reward = swingup_reward(nxt, u, self.reward_weights)
        truncated = (self._steps >= self.max_steps).unsqueeze(-1)
        return TensorDict(
            {
                "observation": nxt.clone(),
                "reward": reward,
                "done": truncated.clone(),
                "terminated": torch.zeros_like(truncated),
                "truncated": truncated,
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def _set_seed(self, seed: int | None) -> None:
        # Deterministic plant: the seed is only recorded (spec §3.6).
        self._seed = seed
