"""The update rules as small functions over tensors (SPEC.md §7). No torchrl types here.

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

from dataclasses import dataclass

import torch

from .approximators import Actor, Critic, ModelPrediction, ProcessModel
from .llr import LLRQuery

__all__ = [
    "MLACGradient",
    "critic_td_update",
    "critic_values",
    "mlac_actor_update",
    "mlac_gradient",
    "sac_actor_update",
]


def critic_values(
    critic: Critic, s_n: torch.Tensor, s_next_n: torch.Tensor
) -> tuple[LLRQuery, torch.Tensor]:
    """One shared kNN call for V(s) and V(s'): (answer at s_n, V' [B, 1]). Both before any write."""
    q = critic.query(torch.stack([s_n, s_next_n], dim=1))
    return q.select(0), q.value[:, 1].detach()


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

    With ``lambda_`` (real step, SPEC.md §7.1): insert the full TD target V + δ, decay all traces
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
    """SAC actor rule (SPEC.md §7.3): Δ = α·δ·ε with the unclipped ε drawn for a; returns Δ [B, 1].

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
    """

    g: torch.Tensor
    prediction: ModelPrediction
    critic_query: LLRQuery


def mlac_gradient(
    model: ProcessModel,
    critic: Critic,
    s_n: torch.Tensor,
    u: torch.Tensor,
    *,
    extra_critic_queries: torch.Tensor | None = None,
    diagnostics: bool = False,
) -> MLACGradient:
    """g = Σ_d ∂V/∂s_d(ŝ')·∂ŝ'_d/∂u by ``torch.autograd.grad`` through ProcessModel → Critic.

    The critic is evaluated at the *predicted* ŝ' (SPEC.md §7.4). ``extra_critic_queries``
    [B, M, n] are answered by the same kNN call (e.g. V at the current state for the TD update).
    While the model holds ≤ 12 samples or the critic ≤ 8, the local slopes are 0 and so is g.
    """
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
    return MLACGradient(g, pred, cq)


@torch.no_grad()
def mlac_actor_update(
    actor: Actor,
    model: ProcessModel,
    critic: Critic,
    s_n: torch.Tensor,
    a: torch.Tensor,
    alpha: float,
    *,
    variant: str = "costa",
    gamma: float = 0.97,
    saturation: float = 0.92,
    action_weight: float = 1.0,
    gradient: MLACGradient | None = None,
    query: LLRQuery | None = None,
    mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """MLAC actor rule (SPEC.md §7.4); returns Δ [B, 1].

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
