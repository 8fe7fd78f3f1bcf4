"""The pure tensor operations of an LLR memory (spec §5), batched over B memories.

No state and no module: every function takes the rows it works on. :class:`~dynamlac_torch.llr.LLR`
owns the buffers and the writes and composes these; benchmarks and other modules call them
directly. Shapes: B memories, N rows, n inputs, ℓ outputs, M queries per memory, k neighbours,
p = n + 1 coefficients (the bias last).
"""

from __future__ import annotations

import math

import torch

__all__ = [
    "check_bounds",
    "fit_blocks",
    "fit_diagnostics",
    "gather_rows",
    "gaussian_weights",
    "knn",
    "pairwise_distances",
    "ridge_fit",
    "scatter_rows",
    "stale_knn",
]


def pairwise_distances(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Euclidean distances a [..., P, n] × b [..., R, n] → [..., P, R], computed directly (not
    through the ‖a‖² − 2ab + ‖b‖² matrix product, which loses digits near 0)."""
    return torch.cdist(a, b, compute_mode="donot_use_mm_for_euclid_dist")


def _mask_neighbours(dist, count, answers, k, slots):
    """k_eff = min(k, count) where the memory answers (else 0); +inf distances and False
    validity on the slots past k_eff. dist [B, M, k] is fresh: masked in place."""
    k_eff = torch.where(answers, count.clamp(max=k), torch.zeros_like(count))
    slots = torch.arange(k, device=dist.device) if slots is None else slots
    slots = slots[None, None, :]
    dist.masked_fill_(slots >= k_eff[:, None, None], math.inf)
    valid = (slots < k_eff[:, None, None]).expand(-1, dist.shape[1], -1)  # [B, M, k]
    return dist, valid, k_eff


def knn(
    q: torch.Tensor,
    inputs: torch.Tensor,
    k: int,
    count: torch.Tensor | None = None,
    min_samples: int = 0,
    *,
    rows: torch.Tensor | None = None,
    slots: torch.Tensor | None = None,
):
    """Exact k nearest rows of q [B, M, n] among ``inputs`` [B, N, n] (sorted, nearest first).

    Args:
        count: [B] filled rows per memory (rows ≥ count are never neighbours; a memory with
            count ≤ ``min_samples`` has none). None: every row is filled and answers.
        rows, slots: ``arange(N)`` and ``arange(k)`` if the caller keeps them.

    Returns:
        (dist [B, M, k], idx [B, M, k] int64, valid [B, M, k] bool, k_eff [B] int64); valid and
        k_eff are None when ``count`` is None (all valid, k_eff = k).
    """
    d = pairwise_distances(q, inputs)  # [B, M, N]
    if count is None:
        dist, idx = d.topk(k, dim=-1, largest=False, sorted=True)
        return dist, idx, None, None
    N = inputs.shape[1]
    rows = torch.arange(N, device=q.device) if rows is None else rows
    # d and dist are fresh tensors: mask them in place (no copies of [B, M, N]).
    d.masked_fill_((rows[None, :] >= count[:, None])[:, None, :], math.inf)
    dist, idx = d.topk(k, dim=-1, largest=False, sorted=True)
    dist, valid, k_eff = _mask_neighbours(dist, count, count > min_samples, k, slots)
    return dist, idx, valid, k_eff


def stale_knn(
    q: torch.Tensor,
    inputs: torch.Tensor,
    snapshot: torch.Tensor,
    k: int,
    count: torch.Tensor | None = None,
    snapshot_count: torch.Tensor | None = None,
    min_samples: int = 0,
    *,
    rows: torch.Tensor | None = None,
    slots: torch.Tensor | None = None,
):
    """The reference's stale kd-tree search (spec §15): neighbours are *selected* among the
    ``snapshot`` [B, N, n] rows (its first ``snapshot_count`` [B]), by the snapshot's
    coordinates, while the returned distances are to the *current* ``inputs`` rows.

    Returns (dist, idx, valid, k_eff) as :func:`knn` (valid, k_eff None when ``count`` is None).
    """
    d = pairwise_distances(q, snapshot)
    if count is not None:
        N = inputs.shape[1]
        rows = torch.arange(N, device=q.device) if rows is None else rows
        d.masked_fill_((rows[None, :] >= snapshot_count[:, None])[:, None, :], math.inf)
    idx = d.topk(k, dim=-1, largest=False, sorted=True).indices
    xk = gather_rows(inputs, idx)  # current rows [B, M, k, n]
    dist = pairwise_distances(q.unsqueeze(-2), xk).squeeze(-2)
    if count is None:
        return dist, idx, None, None
    answers = (count > min_samples) & (snapshot_count > 0)
    dist, valid, k_eff = _mask_neighbours(dist, snapshot_count, answers, k, slots)
    return dist, idx, valid, k_eff


def gaussian_weights(
    dist: torch.Tensor, valid: torch.Tensor, bandwidth_offset: float
) -> torch.Tensor:
    """LWR row weights [..., k]: w_i = exp(−½(d_i/h)²) with h = max valid d_i + offset; 0 where
    not ``valid`` [..., k]."""
    d = torch.where(valid, dist, torch.zeros_like(dist))
    h = d.max(dim=-1, keepdim=True).values + bandwidth_offset
    return torch.exp(-0.5 * (d / h) ** 2) * valid


def fit_blocks(lead: tuple, k: int, n: int, l: int, ridge: float, dtype, device):
    """The constant blocks of a ridge fit with leading shape ``lead``: the ones column
    [..., k, 1], the ridge rows √λ·I [..., p, p] and their zero targets [..., p, ℓ]."""
    p = n + 1
    ones = torch.ones(*lead, k, 1, dtype=dtype, device=device)
    eye = torch.eye(p, dtype=dtype, device=device) * math.sqrt(ridge)
    zeros = torch.zeros(*lead, p, l, dtype=dtype, device=device)
    return ones, eye.expand(*lead, p, p), zeros


def ridge_fit(
    xk: torch.Tensor,
    yk: torch.Tensor,
    w: torch.Tensor | None,
    ridge: float,
    *,
    blocks: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
):
    """Weighted ridge least squares of y ≈ [x, 1]·β (spec §5.2).

    Solves the augmented system [A; √λ·I]·β = [B; 0] (``torch.linalg.lstsq``, driver ``gels``)
    with A = w·[x, 1], B = w·y.

    Args:
        xk: [..., k, n] neighbour inputs; yk: [..., k, ℓ] outputs.
        w: [..., k] row weights (0 excludes a row), or None for unit weights.
        ridge: λ ≥ 0 on all n+1 coefficients.
        blocks: :func:`fit_blocks` of this shape if the caller keeps them.

    Returns:
        (β [..., n+1, ℓ], A [..., k, n+1], B [..., k, ℓ]) — A and B weighted, for the
        diagnostics.
    """
    lead, k = xk.shape[:-2], xk.shape[-2]
    if blocks is None:
        blocks = fit_blocks(lead, k, xk.shape[-1], yk.shape[-1], ridge, xk.dtype, xk.device)
    ones, ridge_rows, zeros = blocks
    a = torch.cat([xk, ones], dim=-1)  # [..., k, n+1]
    b = yk  # [..., k, ℓ]
    if w is not None:  # None: unit weights on every slot
        a = a * w[..., None]
        b = b * w[..., None]
    a_aug = torch.cat([a, ridge_rows], dim=-2)
    b_aug = torch.cat([b, zeros], dim=-2)
    beta = torch.linalg.lstsq(a_aug, b_aug, driver="gels").solution  # [..., n+1, ℓ]
    return beta, a, b


def fit_diagnostics(a, b, w, beta, dist, valid, k_eff, ridge: float):
    """The fit's residual variance [B, M, ℓ] and mean neighbour distance [B, M] (spec §5.4).

    Args:
        a, b, beta: :func:`ridge_fit`'s weighted A [B, M, k, p], B [B, M, k, ℓ] and β.
        w: [B, M, k] the fit's weights (None: unit weights on the ``valid`` rows).
        dist, valid: [B, M, k] neighbour distances and validity; k_eff: [B].

    The variance is RSS / (n_eff − p_eff) with n_eff = Σ w² and p_eff the weighted hat-matrix
    trace; +inf where the memory does not answer, the denominator is not positive, or
    AᵀA + λI is numerically singular.
    """
    resid = a @ beta - b  # [B, M, k, ℓ]
    rss = (resid**2).sum(-2)
    w2 = valid.to(a.dtype) if w is None else w**2
    n_eff = w2.sum(-1)
    p = a.shape[-1]
    gram = a.transpose(-1, -2) @ a + ridge * torch.eye(p, dtype=a.dtype, device=a.device)
    # p_eff = Σ_i w_i²·a_{w,i}ᵀ M⁻¹ a_{w,i}: the weighted hat-matrix trace.
    # A numerically singular M (the ridge lost against huge inputs) makes the fit untrusted
    # (+inf below) instead of raising: ``solve_ex`` reports it in ``info``.
    minv_at, info = torch.linalg.solve_ex(gram, a.transpose(-1, -2))  # [B, M, p, k]
    quad = (a * minv_at.transpose(-1, -2)).sum(-1)  # [B, M, k]
    p_eff = (w2 * quad).sum(-1)
    denom = (n_eff - p_eff).unsqueeze(-1)
    var = rss / denom
    answers = (k_eff > 0)[:, None, None]
    ok = answers & (denom > 0) & torch.isfinite(var) & (info == 0)[..., None]
    var = torch.where(ok, var, torch.full_like(var, math.inf))
    kf = k_eff.clamp(min=1).to(a.dtype)[:, None]
    mean_d = torch.where(valid, dist, torch.zeros_like(dist)).sum(-1) / kf
    mean_d = torch.where(answers[..., 0], mean_d, torch.full_like(mean_d, math.inf))
    return var, mean_d


def check_bounds(low: float, high: float) -> None:
    """Clamp bounds must be finite with low ≤ high."""
    if not (math.isfinite(low) and math.isfinite(high)) or low > high:
        raise ValueError(f"low and high must be finite with low <= high, got ({low}, {high})")


def gather_rows(buf: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Rows ``idx`` [B, ...] of ``buf`` [B, N, d] → [B, ..., d]."""
    B, _, d = buf.shape
    flat = idx.reshape(B, -1)
    out = buf.gather(1, flat.unsqueeze(-1).expand(-1, -1, d))
    return out.reshape(*idx.shape, d)


def scatter_rows(
    buf: torch.Tensor, idx: torch.Tensor, valid: torch.Tensor | None, values: torch.Tensor
) -> None:
    """Write ``values`` [B, m, d] into rows ``idx`` [B, m] of ``buf`` [B, N, d] where ``valid``
    [B, m] (None: everywhere), in place.

    No host sync and a deterministic result: invalid entries are redirected to the first valid
    entry of their learner (writing that entry's value again), or, for a learner without valid
    entries, rewrite the row's current content.
    """
    B, _, d = buf.shape
    idx = idx.clamp(min=0)
    if valid is None:
        buf.scatter_(1, idx[..., None].expand(-1, -1, d), values)
        return
    if idx.shape[1] == 1:
        ix = idx[..., None].expand(-1, -1, d)
        buf.scatter_(1, ix, torch.where(valid[..., None], values, buf.gather(1, ix)))
        return
    has = valid.any(dim=1, keepdim=True)  # [B, 1]
    first = valid.to(torch.int8).argmax(dim=1, keepdim=True)  # [B, 1]
    idx_f = torch.where(valid, idx, idx.gather(1, first))
    val_first = values.gather(1, first[..., None].expand(-1, -1, d))
    vals = torch.where(valid[..., None], values, val_first)
    cur = buf.gather(1, idx_f[..., None].expand(-1, -1, d))
    vals = torch.where(has[..., None], vals, cur)
    buf.scatter_(1, idx_f[..., None].expand(-1, -1, d), vals)
