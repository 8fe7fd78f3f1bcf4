"""Actor, Critic and ProcessModel: thin wrappers over :class:`~dynamlac_torch.llr.LLR` (spec §6).

All states here are the learner's normalised states s_n = s / state_scale (spec §4): for the
pendulum s_n = (θ/(π/10), θ̇/π), so the angle lies in [−10, 10) and the hanging seam is at ±10.
Actions are volts and are never normalised.

Symbols: B learners, u_max the action bound (V), Π the angle period (20), L the seam-crossing
limit (10), τ the duplication margin (0.5), e_θ the unit vector on the angle component.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from .llr import LLR, LLRQuery
from .llr_ops import scatter_rows
from .params import LearnerParams

__all__ = ["Actor", "Critic", "ModelPrediction", "ProcessModel"]


def memory_for(
    params: LearnerParams,
    batch_size: int,
    capacity: int,
    in_dim: int,
    out_dim: int,
    k: int,
    *,
    weighting: str = "uniform",
    exact: bool = False,
    dtype: torch.dtype = torch.float64,
    device: torch.device | str | None = None,
) -> LLR:
    """The LLR memory of one approximator with the learner-wide settings of ``params`` (ridge,
    smoothing, answer threshold; for Gaussian weights the bandwidth offset; unless ``exact``,
    the neighbour search)."""
    extra = {}
    if not exact:
        extra.update(search=params.search, tree_rebuild_every=params.tree_rebuild_every)
    if weighting == "gaussian":
        extra.update(bandwidth_offset=params.model_bandwidth_offset)
    return LLR(
        batch_size,
        capacity,
        in_dim,
        out_dim,
        k,
        ridge=params.ridge,
        weighting=weighting,
        smoothing=params.smoothing,
        smoothing_solver=params.smoothing_solver,
        min_samples_factor=params.min_samples_factor,
        dtype=dtype,
        device=device,
        **extra,
    )


class Actor(nn.Module):
    """Policy mean π(s) = clamp(LLR(s_n), ±u_max) over B learners (spec §6.1).

    Args:
        batch_size: B.
        u_max: action bound, V.
        params: memory size, k, ridge, smoothing and the ``actor_insert`` rule.
        state_dim: n (2 for the pendulum).
        dtype, device: of the memory.
    """

    def __init__(
        self,
        batch_size: int,
        u_max: float,
        params: LearnerParams,
        *,
        state_dim: int = 2,
        action_dim: int = 1,
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
    ) -> None:
        super().__init__()
        self.u_max = float(u_max)
        self.insert_rule = params.actor_insert
        self.llr = memory_for(
            params, batch_size, params.actor_memory, state_dim, action_dim, params.actor_k,
            dtype=dtype, device=device,
        )  # fmt: skip

    def query(self, s_n: torch.Tensor) -> tuple[torch.Tensor, LLRQuery]:
        """π(s) [B, 1] V (clamped) and the memory's answer at s_n [B, n] (its neighbours)."""
        q = self.llr.query(s_n, validate=False)
        return q.value.clamp(-self.u_max, self.u_max), q

    def forward(self, s_n: torch.Tensor) -> torch.Tensor:
        return self.query(s_n)[0]

    @torch.no_grad()
    def query_grid(self, s_n: torch.Tensor) -> torch.Tensor:
        """π at many states per learner: s_n [B, M, n] → [B, M] V."""
        return self.llr.query(s_n).value[..., 0].clamp(-self.u_max, self.u_max)

    @torch.no_grad()
    def insert_and_shift(
        self,
        s_n: torch.Tensor,
        a: torch.Tensor,
        delta: torch.Tensor,
        *,
        query: LLRQuery | None = None,
        mask: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The one actor write (spec §6.1): insert at s_n, then shift by Δ, clamped to ±u_max.

        ``"executed"`` (default, reference): store clamp(a) and add Δ to K_s ∪ {pos};
        ``"paper"`` (§II-D): store clamp(π(s) + Δ) and add Δ to K_s only.

        Args:
            s_n: [B, n] normalised state.
            a: [B, 1] executed (explored) action, V.
            delta: [B, 1] increment Δ, V.
            query: the actor's answer at ``s_n`` on the current memory (reused, else queried).
            mask: [B] bool, learners to update.

        Returns:
            [B] slot of the new sample (−1 when rejected or masked out).
        """
        if query is None:
            query = self.llr.query(s_n, validate=False)
        lo, hi = -self.u_max, self.u_max
        if self.insert_rule == "executed":
            y = a.clamp(lo, hi)
        else:
            y = (query.value.clamp(lo, hi) + delta).clamp(lo, hi)
        pos = self.llr.insert(s_n, y, mask, neighbours=query, validate=False)
        if self.insert_rule == "executed":
            rows, valid = query.with_slot(pos, mask)
        else:
            rows, valid = query.indices, query.valid_for(mask)
        if valid is None:
            self.llr.add_rows(rows, delta, lo, hi)
        else:
            self.llr.add_to(rows, delta, lo, hi, valid, validate=False)
        return pos


class Critic(nn.Module):
    """State value V(s) = LLR(s_n), never clamped on query, with eligibility traces (spec §6.2).

    Buffers: ``traces`` [B, N] (one per memory slot). Output bounds apply on updates only.
    """

    traces: torch.Tensor

    def __init__(
        self,
        batch_size: int,
        params: LearnerParams,
        *,
        state_dim: int = 2,
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
    ) -> None:
        super().__init__()
        self.low, self.high = (float(b) for b in params.critic_bounds)
        self.llr = memory_for(
            params, batch_size, params.critic_memory, state_dim, 1, params.critic_k,
            dtype=dtype, device=device,
        )  # fmt: skip
        self.register_buffer(
            "traces", torch.zeros(batch_size, params.critic_memory, dtype=dtype, device=device)
        )

    def query(self, s_n: torch.Tensor) -> LLRQuery:
        """V at s_n [B, n] or [B, M, n] → answer with ``value`` [B, (M,) 1]."""
        return self.llr.query(s_n, validate=False)

    def forward(self, s_n: torch.Tensor) -> torch.Tensor:
        return self.query(s_n).value

    @torch.no_grad()
    def reset_traces(self, mask: torch.Tensor | None = None) -> None:
        """e ← 0 for the learners in ``mask`` [B] (default all): every episode start."""
        if mask is None:
            self.traces.zero_()
        else:
            self.traces.mul_(~mask[:, None])

    @torch.no_grad()
    def set_traces(self, idx: torch.Tensor, valid: torch.Tensor | None) -> None:
        """Replacing traces: e_j ← 1 on rows ``idx`` [B, m] where ``valid`` [B, m] (None: all)."""
        ones = torch.ones(*idx.shape, 1, dtype=self.traces.dtype, device=idx.device)
        scatter_rows(self.traces.unsqueeze(-1), idx, valid, ones)


@dataclass
class ModelPrediction:
    """Answer of :meth:`ProcessModel.query` at (s_n, u) for B learners.

    Attributes:
        next_state: [B, n] predicted absolute next normalised state, angle re-wrapped
            to [−Π/2, Π/2].
        slopes: [B, n, n+1] ∂ŝ'/∂(s_n, u); the last column is ∂ŝ'/∂u.
        variance: [B, n] residual variance of the local fit (+inf when the model cannot answer).
        mean_distance: [B] mean distance to the neighbours (+inf when it cannot answer).
        k_eff: [B] neighbours used.
    """

    next_state: torch.Tensor
    slopes: torch.Tensor
    variance: torch.Tensor | None
    mean_distance: torch.Tensor | None
    k_eff: torch.Tensor


class ProcessModel(nn.Module):
    """Learned plant f̂(s_n, u) = ŝ'_n: a Gaussian-weighted LLR with seam handling (spec §6.3).

    The memory's input is (s_n, u) (n+1 dims), its output the absolute next state (n dims). The
    angle (component ``angle_index``) is periodic: transitions across the seam are stored
    unwrapped, samples near the seam are duplicated one period away, and predictions are
    re-wrapped once.
    """

    def __init__(
        self,
        batch_size: int,
        params: LearnerParams,
        *,
        state_dim: int = 2,
        action_dim: int = 1,
        angle_index: int | None = 0,
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
    ) -> None:
        super().__init__()
        self.state_dim = state_dim
        self.angle_index = angle_index
        self.period = params.angle_period
        self.half = params.angle_period / 2
        self.cross_limit = params.cross_limit
        self.margin = params.seam_margin
        # LWR, always exact search (the reference rebuilt the model's tree on every insert).
        self.llr = memory_for(
            params, batch_size, params.model_memory, state_dim + action_dim, state_dim,
            params.model_k, weighting="gaussian", exact=True, dtype=dtype, device=device,
        )  # fmt: skip
        e = torch.zeros(state_dim, dtype=dtype, device=device)
        if angle_index is not None:
            e[angle_index] = 1.0
        self.register_buffer("_e_theta", e, persistent=False)

    def query(
        self, s_n: torch.Tensor, u: torch.Tensor, *, diagnostics: bool = True
    ) -> ModelPrediction:
        """Predict ŝ'_n [B, n] at s_n [B, n], u [B, 1]; differentiable in u (and s_n)."""
        q = self.llr.query(torch.cat([s_n, u], dim=-1), diagnostics=diagnostics, validate=False)
        nxt = q.value
        if self.angle_index is not None:
            # One shift each way, as the reference (not a modulo): angles end in [−Π/2, Π/2].
            th = nxt[:, self.angle_index]
            th = torch.where(th < -self.half, th + self.period, th)
            th = torch.where(th > self.half, th - self.period, th)
            nxt = torch.cat(
                [nxt[:, : self.angle_index], th[:, None], nxt[:, self.angle_index + 1 :]], dim=-1
            )
        return ModelPrediction(nxt, q.slopes, q.variance, q.mean_distance, q.k_eff)

    @torch.no_grad()
    def write(
        self,
        s_n: torch.Tensor,
        u: torch.Tensor,
        s_next_n: torch.Tensor,
        mask: torch.Tensor | None = None,
    ) -> None:
        """Store one real transition per learner with periodic padding (spec §6.3).

        1–4 insertions per learner: the primary (or, across the seam, two unwrapped primaries),
        each followed by its duplicate one period away when its input angle is within τ of the
        seam. Args: s_n [B, n], u [B, 1], s_next_n [B, n], mask [B] bool.
        """
        B = s_n.shape[0]
        if mask is None:
            mask = torch.ones(B, dtype=torch.bool, device=s_n.device)
        if self.angle_index is None:
            self.llr.insert(torch.cat([s_n, u], -1), s_next_n, mask, validate=False)
            return
        e = self._e_theta * self.period
        i = self.angle_index
        jump = s_next_n[:, i] - s_n[:, i]
        fwd = (jump < -self.cross_limit)[:, None]  # wrapped forward through +10 → −10
        bwd = (jump > self.cross_limit)[:, None]  # wrapped backward through −10 → +10
        zero = torch.zeros_like(s_n)
        x1 = s_n + torch.where(bwd, e, zero)
        y1 = s_next_n + torch.where(fwd, e, zero)
        x2 = s_n - torch.where(fwd, e, zero)
        y2 = s_next_n - torch.where(bwd, e, zero)
        crossing = (fwd | bwd)[:, 0]
        for x, y, m in ((x1, y1, mask), (x2, y2, mask & crossing)):
            self.llr.insert(torch.cat([x, u], -1), y, m, validate=False)
            low = x[:, i] < -self.half + self.margin
            high = x[:, i] > self.half - self.margin
            shift = torch.where(low[:, None], e, torch.where(high[:, None], -e, zero))
            self.llr.insert(
                torch.cat([x + shift, u], -1), y + shift, m & (low | high), validate=False
            )
