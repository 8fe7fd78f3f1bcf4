"""The update rules as small functions over tensors (spec §7). No torchrl types here.

Real and simulated (Dyna) steps call the same functions with different arguments:

* :func:`critic_td_update` — TD(0) target insertion plus either replacing eligibility traces over
  all N slots (real step, ``lambda_`` given, §7.1) or a set update on K ∪ {pos} (simulated, §7.2);
* :func:`sac_actor_update` — Δ = α·δ·ε (§7.3);
* :func:`mlac_gradient` / :func:`mlac_actor_update` — Δ = α·∂V(f̂(s, u))/∂u with the gradient by
  autograd through ProcessModel → Critic (§7.4), never by hand-written Jacobians.

All states are normalised (s_n); δ, r, V are in return units; a, ε, Δ in volts. Shapes: B
learners, n state dims; ``mask`` [B] bool selects the learners that update (default all).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import NamedTuple

import torch

from .approximators import Actor, Critic, ModelPrediction, ProcessModel
from .llr import LLRQuery
from .params import LearnerParams

__all__ = [
    "MLACGradient",
    "MLACSettings",
    "StepSizes",
    "TDQuery",
    "UpdateResult",
    "actor_critic_update",
    "critic_td_update",
    "critic_values",
    "mlac_actor_update",
    "mlac_gradient",
    "sac_actor_update",
]


class TDQuery(NamedTuple):
    """What one TD update needs from the critic, answered before any write: ``state``, the
    critic's answer at s_n (V(s) [B, 1] and its neighbours, reused by the write), and
    ``v_next``, V(s') [B, 1] detached."""

    state: LLRQuery
    v_next: torch.Tensor


def critic_values(critic: Critic, s_n: torch.Tensor, s_next_n: torch.Tensor) -> TDQuery:
    """One shared kNN call for V(s) and V(s') (both before any write)."""
    q = critic.query(torch.stack([s_n, s_next_n], dim=1))
    return TDQuery(q.select(0), q.value[:, 1].detach())


@torch.no_grad()
def critic_td_update(
    critic: Critic,
    s_n: torch.Tensor,
    r: torch.Tensor,
    v_next: torch.Tensor,
    *,
    alpha: float,
    gamma: float,
    lambda_: float | None = None,
    query: LLRQuery | None = None,
    mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """TD update of the critic at s_n; returns δ = r + γ·V' − V(s) [B, 1].

    With ``lambda_`` (real step, spec §7.1): insert the full TD target V + δ, decay all traces
    by λγ, set e = 1 on the k_eff neighbours of s and on the new slot, then add α·δ·e to every
    slot (0 to the new slot, which already holds V + δ) clamped to the critic bounds.
    Without (simulated step, §7.2): insert V + δ and add α·δ to K ∪ {pos}; traces untouched.

    Args:
        critic: the critic.
        s_n: [B, n] state.
        r: [B, 1] reward.
        v_next: [B, 1] V(s'), queried before this update (truncation bootstraps: no masking).
        alpha, gamma: step size and discount.
        lambda_: trace decay (real step) or None (simulated step).
        query: the critic's answer at s_n on the current memory (reused, else queried).
        mask: [B] learners to update.
    """
    if query is None:
        query = critic.query(s_n)
    v = query.value
    delta = r + gamma * v_next - v
    pos = critic.llr.insert(s_n, v + delta, mask, neighbours=query, validate=False)
    if lambda_ is None:
        rows, ok = query.with_slot(pos, mask)
        if ok is None:
            critic.llr.add_rows(rows, alpha * delta, critic.low, critic.high)
        else:
            critic.llr.add_to(rows, alpha * delta, critic.low, critic.high, ok, validate=False)
        return delta
    valid = query.valid_for(mask)  # None: every slot valid, every learner updated
    decay = torch.full_like(delta, lambda_ * gamma)
    if mask is not None:
        decay = torch.where(mask[:, None], decay, torch.ones_like(decay))
    critic.traces.mul_(decay)
    critic.set_traces(query.indices, valid)
    critic.set_traces(pos[:, None], (pos >= 0)[:, None])
    step = alpha * delta * critic.traces  # [B, N]
    # The new sample already holds the full target V + δ: u_pos = 0 (§7.1 step 6). Only the
    # slot's entry is multiplied by 0 (by 1 for a rejected sample, which rewrites row 0
    # unchanged) instead of the whole row by a [B, N] keep-mask: the same bits, 2 ops not 4.
    row = pos.clamp(min=0)[:, None]
    step.scatter_(1, row, step.gather(1, row) * (pos < 0)[:, None])
    if mask is not None:
        step = step * mask[:, None]
    critic.llr.add_all(step, critic.low, critic.high, validate=False)
    return delta


@torch.no_grad()
def sac_actor_update(
    actor: Actor,
    s_n: torch.Tensor,
    a: torch.Tensor,
    eps: torch.Tensor,
    delta: torch.Tensor,
    alpha: float,
    *,
    query: LLRQuery | None = None,
    mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """SAC actor rule (spec §7.3): Δ = α·δ·ε with the unclipped ε drawn for a; returns Δ [B, 1].

    Args: s_n [B, n]; a [B, 1] executed action; eps [B, 1] unclipped noise; delta [B, 1] TD error.
    """
    step = alpha * delta * eps
    actor.insert_and_shift(s_n, a, step, query=query, mask=mask)
    return step


@dataclass
class MLACGradient:
    """g = ∂V(f̂(s_n, u))/∂u [B, 1] with the pieces it was computed from (all detached).

    Attributes:
        g: [B, 1] return units per volt.
        prediction: the model's answer at (s_n, u) (ŝ' and the trust diagnostics).
        critic_query: the critic's answer at ŝ' and the extra points ([B, 1 + M, n] queries).
        td: with ``td=True``, the TD update's critic answers from the same kNN call: V(s_n) and
            V(s') at the given ``next_state`` (real step) or at ŝ' (simulated step).
    """

    g: torch.Tensor
    prediction: ModelPrediction
    critic_query: LLRQuery
    td: TDQuery | None = None


def mlac_gradient(
    model: ProcessModel,
    critic: Critic,
    s_n: torch.Tensor,
    u: torch.Tensor,
    *,
    td: bool = False,
    next_state: torch.Tensor | None = None,
    diagnostics: bool = False,
    extra_critic_queries: torch.Tensor | None = None,
) -> MLACGradient:
    """g = Σ_d ∂V/∂s_d(ŝ')·∂ŝ'_d/∂u by ``torch.autograd.grad`` through ProcessModel → Critic.

    The critic is evaluated at the *predicted* ŝ' (spec §7.4). With ``td=True`` the same kNN
    call also answers V(s_n) and V(``next_state``) [B, n] for the TD update that follows
    (``next_state=None``: the simulated step, whose next state is ŝ' itself); see
    :attr:`MLACGradient.td`. While the model holds ≤ 12 samples or the critic ≤ 8, the local
    slopes are 0 and so is g.

    ``extra_critic_queries`` [B, M, n] (deprecated, use ``td``) are answered by the same call.
    """
    if extra_critic_queries is not None:
        warnings.warn(
            "mlac_gradient(extra_critic_queries=...) is deprecated; use td=True (and "
            "next_state=) and read MLACGradient.td",
            DeprecationWarning,
            stacklevel=2,
        )
        if td:
            raise ValueError("td=True and extra_critic_queries cannot be combined")
    elif td:
        extra_critic_queries = (
            s_n[:, None] if next_state is None else torch.stack([s_n, next_state], dim=1)
        )
    with torch.enable_grad():
        uu = u.detach().requires_grad_(True)
        pred = model.query(s_n.detach(), uu, diagnostics=diagnostics)
        points = pred.next_state.unsqueeze(1)
        if extra_critic_queries is not None:
            points = torch.cat([points, extra_critic_queries.detach()], dim=1)
        cq = critic.query(points)
        (g,) = torch.autograd.grad(cq.value[:, 0].sum(), uu)
    pred = ModelPrediction(
        pred.next_state.detach(), pred.slopes, pred.variance, pred.mean_distance, pred.k_eff
    )
    cq.value = cq.value.detach()
    answers = None
    if td:
        # Query order [ŝ', s_n, s'?]: V(s') is the last point, ŝ' itself when none was given.
        answers = TDQuery(cq.select(1), cq.value[:, 0 if next_state is None else 2])
    return MLACGradient(g, pred, cq, answers)


@torch.no_grad()
def mlac_actor_update(
    actor: Actor,
    model: ProcessModel,
    critic: Critic,
    s_n: torch.Tensor,
    a: torch.Tensor,
    alpha: float,
    *,
    variant: str = LearnerParams.mlac_variant,
    gamma: float = LearnerParams.gamma,
    saturation: float = LearnerParams.grondman_saturation,
    action_weight: float = 1.0,
    gradient: MLACGradient | None = None,
    query: LLRQuery | None = None,
    mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """MLAC actor rule (spec §7.4); returns Δ [B, 1]. Defaults: those of
    :class:`~dynamlac_torch.params.LearnerParams`.

    ``"costa"`` (default, paper eq. (8)): Δ = α·g with g at the executed action a, the critic at
    the predicted ŝ' (``gradient`` may carry it, computed before the model write).
    ``"grondman"``: u_π = π(s); g = γ·∂V/∂s(ŝ'_π)·∂ŝ'/∂u(s, u_π) − 2·w_u·u_π, zeroed where
    abs(u_π) > saturation·u_max; the write still stores the executed a.
    """
    if query is None:
        query = actor.llr.query(s_n, validate=False)
    if variant == "costa":
        if gradient is None:
            gradient = mlac_gradient(model, critic, s_n, a)
        g = gradient.g
    elif variant == "grondman":
        u_pi = query.value.clamp(-actor.u_max, actor.u_max)
        grad = mlac_gradient(model, critic, s_n, u_pi).g
        g = gamma * grad - 2.0 * action_weight * u_pi
        g = torch.where(u_pi.abs() > saturation * actor.u_max, torch.zeros_like(g), g)
    else:
        raise ValueError(f"variant must be one of ['costa', 'grondman'], got {variant!r}")
    step = alpha * g
    actor.insert_and_shift(s_n, a, step, query=query, mask=mask)
    return step


@dataclass(frozen=True)
class StepSizes:
    """The constants of one actor-critic update (real: Table I; simulated: the planner's).

    Attributes:
        actor: α_a, the actor's step size.
        critic: α_c, the critic's step size.
        gamma: γ, the discount (also the Grondman gradient's factor).
        lambda_: λ for the traced real update; None for the simulated (set) update.
    """

    actor: float
    critic: float
    gamma: float
    lambda_: float | None = None


@dataclass(frozen=True)
class MLACSettings:
    """Which MLAC actor gradient to use (:attr:`LearnerParams.mlac_variant` and its saturation)."""

    variant: str
    saturation: float


@dataclass
class UpdateResult:
    """What one actor-critic update did: δ [B, 1] (return units) and the actor's Δ [B, 1] (V)."""

    td_error: torch.Tensor
    actor_step: torch.Tensor


@torch.no_grad()
def actor_critic_update(
    rule: str,
    actor: Actor,
    critic: Critic,
    model: ProcessModel | None,
    s_n: torch.Tensor,
    a: torch.Tensor,
    eps: torch.Tensor,
    r: torch.Tensor,
    s_next_n: torch.Tensor,
    sizes: StepSizes,
    *,
    mlac: MLACSettings | None = None,
    actor_query: LLRQuery | None = None,
    gradient: MLACGradient | None = None,
    mask: torch.Tensor | None = None,
) -> UpdateResult:
    """One actor-critic update at (s, a, r, s'): the real step and every planning iteration.

    ``rule="sac"`` (spec §7.1–7.3): the TD update from V(s), V(s') of one kNN call, then
    Δ = α_a·δ·ε. ``rule="mlac"`` (§7.4): the actor first, with g at the executed a and the
    critic at ŝ' (``gradient`` with ``td`` answers, computed before any write; computed here
    if None), then the TD update from the same call's V(s), V(s'). The process model is not
    written here (the real step writes its transition, planning never does).

    Args:
        rule: ``"sac"`` or ``"mlac"``.
        actor, critic, model: the memories (``model`` only for MLAC).
        s_n: [B, n] state; a: [B, 1] executed action; eps: [B, 1] its unclipped noise;
        r: [B, 1] reward; s_next_n: [B, n] next state (the prediction ŝ' when simulated).
        sizes: step sizes, γ, and λ (real) or None (simulated).
        mlac: the MLAC gradient variant (required with ``rule="mlac"``).
        actor_query: the actor's answer at s_n on the current memory (reused, else queried).
        mask: [B] learners that update (default all).
    """

    def td_step(td: TDQuery) -> torch.Tensor:
        return critic_td_update(
            critic,
            s_n,
            r,
            td.v_next,
            alpha=sizes.critic,
            gamma=sizes.gamma,
            lambda_=sizes.lambda_,
            query=td.state,
            mask=mask,
        )

    if rule == "sac":
        delta = td_step(critic_values(critic, s_n, s_next_n))
        step = sac_actor_update(
            actor, s_n, a, eps, delta, sizes.actor, query=actor_query, mask=mask
        )
        return UpdateResult(delta, step)
    if rule != "mlac":
        raise ValueError(f"rule must be one of ['sac', 'mlac'], got {rule!r}")
    if mlac is None:
        raise ValueError("mlac settings are required with rule='mlac'")
    if gradient is None:
        gradient = mlac_gradient(model, critic, s_n, a, td=True, next_state=s_next_n)
    elif gradient.td is None:
        raise ValueError("gradient must carry the TD answers (mlac_gradient(..., td=True))")
    step = mlac_actor_update(
        actor,
        model,
        critic,
        s_n,
        a,
        sizes.actor,
        variant=mlac.variant,
        gamma=sizes.gamma,
        saturation=mlac.saturation,
        gradient=gradient,
        query=actor_query,
        mask=mask,
    )
    # The actor update does not touch the critic: V(s) and V(s') of the gradient's kNN call
    # are still current (spec §9.5 step 6).
    return UpdateResult(td_step(gradient.td), step)
