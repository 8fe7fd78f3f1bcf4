"""Locally linear regression (LLR) memory, batched over B independent learners (spec §5).

Symbols:
    B   learners in the batch          N   capacity (rows per learner)
    n   input dimension                ℓ   output dimension
    k   neighbours per query           k_eff = min(k, count)
    λ   ridge on all n+1 coefficients (the bias included)

A query at q finds the k_eff nearest stored inputs (exact brute force, ``torch.cdist``), fits the
affine model y ≈ [x, 1]·β on them by ridge least squares (``torch.linalg.lstsq`` on the
augmented system [A; √λ·I]·β = [B; 0], driver ``gels``) and answers ŷ = [q, 1]·β. Only that last
product uses the live query, so autograd through ``value`` returns exactly the local slopes
(spec §5.3). A memory that holds ≤ 4·n samples answers 0.

Insertion smooths the neighbours' outputs towards the local model, updates the EVENLY relevances
and, once the memory is full, replaces the most crowded row only if the new sample is less
crowded (spec §5.5). All state is in buffers; all writes are in place under ``no_grad``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch
from torch import nn

from . import llr_ops as ops
from ._validation import check_choice, check_int, check_nonnegative, check_positive, check_tensor

__all__ = ["LLR", "LLRQuery"]

WEIGHTINGS = ("uniform", "gaussian")
SMOOTHINGS = ("simultaneous", "sequential")
SMOOTHING_SOLVERS = ("loop", "triangular")
SEARCHES = ("exact", "reference_tree")


@dataclass
class LLRQuery:
    """Answer of :meth:`LLR.query` for queries ``q`` of shape [B, n] or [B, M, n].

    Below, ``...`` is empty for [B, n] queries and ``M`` for [B, M, n] queries.

    Attributes:
        value: [B, ..., ℓ] prediction ŷ = [q, 1]·β (differentiable in q).
        slopes: [B, ..., ℓ, n] local slopes J = ∂ŷ/∂q.
        bias: [B, ..., ℓ] bias row of β (ŷ = J·q + bias).
        indices: [B, ..., k] neighbour rows (meaningful where ``valid``).
        valid: [B, ..., k] bool, the k_eff valid neighbours (all False while count ≤ 4·n).
        distances: [B, ..., k] Euclidean distances to the neighbours (+inf where invalid).
        k_eff: [B] int64, min(k, count), 0 while the memory cannot answer.
        variance: [B, ..., ℓ] residual variance of the fit (spec §5.4), or None if not asked.
        mean_distance: [B, ...] mean distance to the valid neighbours, or None if not asked.
        beta: [B, ..., n+1, ℓ] the fitted coefficients (detached).
        dense: every slot of ``valid`` is True (all memories full): writers may skip masks.
    """

    value: torch.Tensor
    slopes: torch.Tensor
    bias: torch.Tensor
    indices: torch.Tensor
    valid: torch.Tensor
    distances: torch.Tensor
    k_eff: torch.Tensor
    variance: torch.Tensor | None
    mean_distance: torch.Tensor | None
    beta: torch.Tensor
    dense: bool = False

    def valid_for(self, mask: torch.Tensor | None) -> torch.Tensor | None:
        """``valid`` restricted to the learners in ``mask`` [B]; None when every slot is valid."""
        if mask is None:
            return None if self.dense else self.valid
        return self.valid & mask[:, None]

    def with_slot(
        self, pos: torch.Tensor, mask: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The rows K ∪ {pos} [B, k+1] an insertion at this query's point updates, and which of
        them take part [B, k+1] (None: all). ``pos`` [B] is insert's result (−1: rejected)."""
        valid = self.valid_for(mask)
        if valid is None:
            # A rejected sample lists K's first row a second time instead: a set update writes
            # a row listed twice once, so this changes nothing and needs no mask.
            slot = torch.where(pos >= 0, pos, self.indices[:, 0])
            return torch.cat([self.indices, slot[:, None]], dim=1), None
        rows = torch.cat([self.indices, pos[:, None]], dim=1)
        return rows, torch.cat([valid, (pos >= 0)[:, None]], dim=1)

    def select(self, m: int) -> LLRQuery:
        """Query ``m`` of a [B, M, n] answer, as the answer of a [B, n] query."""

        def pick(t):
            return None if t is None else t[:, m]

        return LLRQuery(
            pick(self.value),
            pick(self.slopes),
            pick(self.bias),
            pick(self.indices),
            pick(self.valid),
            pick(self.distances),
            self.k_eff,
            pick(self.variance),
            pick(self.mean_distance),
            pick(self.beta),
            self.dense,
        )


class LLR(nn.Module):
    """A batch of B LLR memories with fixed capacity N (spec §5).

    Args:
        batch_size: B ≥ 1 independent memories.
        capacity: N ≥ 1 rows per memory.
        in_dim: n ≥ 1.
        out_dim: ℓ ≥ 1.
        k: neighbours, 2 ≤ k ≤ N.
        ridge: λ ≥ 0 on all n+1 coefficients (default 1e-6). With λ = 0 the fit of a
            rank-deficient neighbourhood is undefined; keep it positive.
        weighting: ``"uniform"`` (LLR: actor, critic) or ``"gaussian"`` (LWR: process model,
            w_i = √exp(−(d_i/h)²), h = max d_i + ``bandwidth_offset``).
        smoothing: ``"simultaneous"`` (default) or ``"sequential"`` neighbour smoothing on insert.
        smoothing_solver: how ``"sequential"`` smoothing is computed. ``"loop"`` (default): k
            refits one after another, each on the outputs the previous ones wrote.
            ``"triangular"``: the same recurrence solved at once — every refit is linear in
            the k outputs (its row of the hat matrix H), so the in-place order makes the new
            outputs y' solve (I − L)·y' = (H − L)·y with L the strictly lower part of H in
            processing order; one batched fit and one triangular solve instead of k fits.
            Equal to the loop up to rounding (not bit for bit), several times cheaper.
            Simultaneous smoothing has no in-place order and ignores it (like
            ``tree_rebuild_every`` with exact search), so one setting can serve a whole grid.
        bandwidth_offset: > 0, added to the largest neighbour distance for the Gaussian bandwidth.
        min_samples_factor: a memory answers only when count > factor·n (default 4).
        search: ``"exact"`` (default: brute force over the current rows) or
            ``"reference_tree"``, the reference's stale kd-tree: neighbours are *selected* among
            a snapshot of the inputs taken after every ``tree_rebuild_every``-th stored sample
            (rejected samples do not count), while distances, weights, fits, smoothing and
            relevances read the *current* rows. The newest samples since the snapshot are
            invisible, and a row replaced since then is found at its old place but answers with
            its new (x, y). With ``tree_rebuild_every=1`` it equals exact search bit for bit.
        tree_rebuild_every: ≥ 1, stored samples between snapshots (``"reference_tree"`` only).
        dtype: float dtype of the memory and of every query.
        device: torch device.

    Buffers:
        inputs [B, N, n], outputs [B, N, ℓ], relevance [B, N], count [B] (int64); with
        ``search="reference_tree"`` also tree_inputs [B, N, n] (the snapshot), tree_count [B]
        (rows it holds) and tree_pending [B] (samples stored since it was taken).
    """

    inputs: torch.Tensor
    outputs: torch.Tensor
    relevance: torch.Tensor
    count: torch.Tensor

    def __init__(
        self,
        batch_size: int,
        capacity: int,
        in_dim: int,
        out_dim: int,
        k: int,
        *,
        ridge: float = 1e-6,
        weighting: str = "uniform",
        smoothing: str = "simultaneous",
        smoothing_solver: str = "loop",
        bandwidth_offset: float = 0.01,
        min_samples_factor: int = 4,
        search: str = "exact",
        tree_rebuild_every: int = 5,
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
    ) -> None:
        super().__init__()
        self.batch_size = check_int("batch_size", batch_size, 1)
        self.capacity = check_int("capacity", capacity, 1)
        self.in_dim = check_int("in_dim", in_dim, 1)
        self.out_dim = check_int("out_dim", out_dim, 1)
        if capacity < 2:
            raise ValueError(
                f"capacity must be >= 2 so that k in [2, capacity] exists, got {capacity}"
            )
        self.k = check_int("k", k, 2, capacity)
        self.ridge = check_nonnegative("ridge", ridge)
        self.weighting = check_choice("weighting", weighting, WEIGHTINGS)
        self.smoothing = check_choice("smoothing", smoothing, SMOOTHINGS)
        self.smoothing_solver = check_choice(
            "smoothing_solver", smoothing_solver, SMOOTHING_SOLVERS
        )
        self.bandwidth_offset = check_positive("bandwidth_offset", bandwidth_offset)
        self.min_samples_factor = check_int("min_samples_factor", min_samples_factor, 0)
        self.search = check_choice("search", search, SEARCHES)
        self.tree_rebuild_every = check_int("tree_rebuild_every", tree_rebuild_every, 1)
        if dtype not in (torch.float32, torch.float64):
            raise TypeError(f"dtype must be torch.float32 or torch.float64, got {dtype}")
        B, N = batch_size, capacity
        self.register_buffer("inputs", torch.zeros(B, N, in_dim, dtype=dtype, device=device))
        self.register_buffer("outputs", torch.zeros(B, N, out_dim, dtype=dtype, device=device))
        self.register_buffer("relevance", torch.zeros(B, N, dtype=dtype, device=device))
        self.register_buffer("count", torch.zeros(B, dtype=torch.int64, device=device))
        if self.search == "reference_tree":
            # Registered only in this mode, so the default state_dict is unchanged.
            self.register_buffer("tree_inputs", torch.zeros_like(self.inputs))
            self.register_buffer("tree_count", torch.zeros_like(self.count))
            self.register_buffer("tree_pending", torch.zeros_like(self.count))
        # Host-side cache: once every memory is full (and so answers with k_eff = k), the
        # neighbour search needs no masks. Counts never decrease except through reset() and
        # load_state_dict(), which clear it.
        self._ready = False
        self._consts: dict = {}
        self._memo: tuple | None = None

    def extra_repr(self) -> str:
        return (
            f"B={self.batch_size}, N={self.capacity}, n={self.in_dim}, l={self.out_dim}, "
            f"k={self.k}, weighting={self.weighting!r}, smoothing={self.smoothing!r}"
            + (
                f", smoothing_solver={self.smoothing_solver!r}"
                if self.smoothing_solver != "loop"
                else ""
            )
            + (
                f", search='reference_tree', tree_rebuild_every={self.tree_rebuild_every}"
                if self.search == "reference_tree"
                else ""
            )
        )

    @property
    def dtype(self) -> torch.dtype:
        """Float dtype of the memory and of every query (follows ``.to(dtype)``)."""
        return self.inputs.dtype

    def _apply(self, fn, recurse=True):
        # .to(dtype/device) moves the buffers; the cached constants and the kept answer were
        # made for the old ones.
        super()._apply(fn, recurse)
        self._ready = False
        self._consts = {}
        self._memo = None
        return self

    @property
    def min_samples(self) -> int:
        """A memory answers only when count > this number (4·n by default)."""
        return self.min_samples_factor * self.in_dim

    # ------------------------------------------------------------------------------------------
    # Public API
    # ------------------------------------------------------------------------------------------
    def query(
        self, x: torch.Tensor, *, diagnostics: bool = False, validate: bool = True
    ) -> LLRQuery:
        """Predict at ``x`` [B, n] or [B, M, n] (spec §5.2–§5.4).

        Args:
            x: queries in the memory's dtype; may require grad (``value`` is differentiable).
            diagnostics: also compute ``variance`` and ``mean_distance`` (the model's trust test).
            validate: check shape, dtype and finiteness of ``x`` (internal callers skip it).
        """
        if validate:
            self._check_query(x)
        # The last answer is kept with the memory's buffer versions: asking again at the same
        # points of an unchanged memory (the actor at s_t, once to act and once to learn)
        # returns it instead of searching again. Only without autograd through x.
        memo = self._memo
        reuse = not x.requires_grad
        if (
            reuse
            and memo is not None
            and self._unchanged_since(memo[0])
            and (memo[2] or not diagnostics)
            and memo[1].shape == x.shape
            and torch.equal(memo[1], x)
        ):
            return memo[3]
        single = x.dim() == 2
        q = x.unsqueeze(1) if single else x
        res = self._query(q, diagnostics=diagnostics)
        if single:
            res = _squeeze_query(res)
        self._memo = (self._buffer_versions(), x.clone(), diagnostics, res) if reuse else None
        return res

    def _buffer_versions(self) -> tuple:
        """What a query reads — inputs, outputs, count — as (tensor, in-place version) pairs
        (every in-place write, by this class or by hand, bumps a tensor's version)."""
        return tuple((b, b._version) for b in (self.inputs, self.outputs, self.count))

    def _unchanged_since(self, versions: tuple) -> bool:
        return all(
            b is old and b._version == v
            for b, (old, v) in zip((self.inputs, self.outputs, self.count), versions, strict=True)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``query(x).value`` — lets the memory sit inside TensorDictModules."""
        return self.query(x).value

    @torch.no_grad()
    def insert(
        self,
        x: torch.Tensor,
        y: torch.Tensor,
        mask: torch.Tensor | None = None,
        *,
        neighbours: LLRQuery | None = None,
        validate: bool = True,
    ) -> torch.Tensor:
        """Insert one sample per learner (spec §5.5): smoothing, relevance, EVENLY slot.

        Args:
            x: [B, n] input.
            y: [B, ℓ] output, stored as given (callers clamp).
            mask: [B] bool; learners with False are untouched. Default: all.
            neighbours: a :meth:`query` result at the same ``x`` [B, n] on the current memory,
                to reuse its neighbour search (and, for uniform weights, its fit).
            validate: check the arguments.

        Returns:
            [B] int64 slot written per learner, −1 when rejected or masked out.
        """
        B, n, l = self.batch_size, self.in_dim, self.out_dim
        if validate:
            check_tensor("x", x, shape=(B, n), dtype=self.dtype)
            check_tensor("y", y, shape=(B, l), dtype=self.dtype)
            if mask is not None:
                check_tensor("mask", mask, shape=(B,), dtype=torch.bool)
        if mask is not None and neighbours is None:
            # One host read decides how much work the mask leaves: nobody inserts → nothing to
            # do; a few learners → insert into those memories only (the per-learner work, the
            # Gaussian smoothing's k fits above all, scales with the learners that take part).
            # Both give the same result bit for bit: every per-learner op is batch-invariant.
            taking = int(mask.sum())
            if taking == 0:
                return torch.full((B,), -1, dtype=torch.int64, device=x.device)
            if taking < B:
                return self._insert_some(mask, x, y)
        elif mask is not None and not bool(mask.any()):
            return torch.full((B,), -1, dtype=torch.int64, device=x.device)
        return self._insert(x, y, mask, neighbours)

    def _insert(
        self, x: torch.Tensor, y: torch.Tensor, mask: torch.Tensor | None, neighbours
    ) -> torch.Tensor:
        """The insertion itself (spec §5.5 steps 2–5) for the learners in ``mask``: smooth
        the neighbours, update the relevances, choose the slot, store. Returns the slots [B]."""
        B = self.batch_size
        if neighbours is None:
            neighbours = _squeeze_query(self._query(x.unsqueeze(1), diagnostics=False))
        idx, dist = neighbours.indices, neighbours.distances
        # None: every slot valid and every learner taking part (full memories, no mask), so the
        # masks below are all True and are skipped — the arithmetic is the same bit for bit.
        valid = neighbours.valid_for(mask)
        xk = ops.gather_rows(self.inputs, idx)  # [B, k, n]
        # Pairwise distances inside K: relevances and the Gaussian smoothing bandwidths.
        dkk = ops.pairwise_distances(xk, xk)  # [B, k, k]
        self._smooth(x, xk, idx, valid, dkk, neighbours)
        # EVENLY relevance (spec §5.5 step 3): mean distance to the members of K.
        if valid is None:
            denom = float(self.k)
            rel_k = dkk.sum(-1) / denom  # [B, k]
            self.relevance.scatter_(1, idx, rel_k)
            rel_new = dist.sum(-1) / denom  # [B]
        else:
            denom = valid.sum(-1).clamp(min=1).to(self.dtype)  # k_eff, at least 1
            rel_k = (dkk * valid[:, None, :]).sum(-1) / denom[:, None]
            ops.scatter_rows(self.relevance.unsqueeze(-1), idx, valid, rel_k.unsqueeze(-1))
            rel_new = torch.where(valid, dist, torch.zeros_like(dist)).sum(-1) / denom
        # Slot (step 4): append while not full, else evict the lowest-index most crowded row
        # only if the new sample is less crowded than it.
        min_rel, min_pos = self.relevance.min(dim=1)
        if valid is None:  # all full, all taking part
            accept = rel_new > min_rel
            pos = torch.where(accept, min_pos, torch.full_like(min_pos, -1))
        else:
            if mask is None:
                mask = torch.ones(B, dtype=torch.bool, device=x.device)
            full = self.count >= self.capacity
            accept = mask & (~full | (rel_new > min_rel))
            pos = torch.where(full, min_pos, self.count.clamp(max=self.capacity - 1))
            self.count.add_((mask & ~full).to(self.count.dtype))
            pos = torch.where(accept, pos, torch.full_like(pos, -1))
        # Store (step 5) without host syncs: rejected learners rewrite their own row.
        row = pos.clamp(min=0)[:, None]
        ok = accept[:, None]
        ops.scatter_rows(self.inputs, row, ok, x.unsqueeze(1))
        ops.scatter_rows(self.outputs, row, ok, y.unsqueeze(1))
        ops.scatter_rows(self.relevance.unsqueeze(-1), row, ok, rel_new[:, None, None])
        if self.search == "reference_tree":
            self._update_tree(accept)
        return pos

    def _update_tree(self, stored: torch.Tensor) -> None:
        """Count the stored samples [B] bool and re-snapshot the memories that reached
        ``tree_rebuild_every`` of them (the reference's periodic kd-tree rebuild)."""
        self.tree_pending.add_(stored.to(self.tree_pending.dtype))
        rebuild = self.tree_pending >= self.tree_rebuild_every
        self.tree_inputs.copy_(torch.where(rebuild[:, None, None], self.inputs, self.tree_inputs))
        self.tree_count.copy_(torch.where(rebuild, self.count, self.tree_count))
        self.tree_pending.masked_fill_(rebuild, 0)

    def _insert_some(self, mask: torch.Tensor, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """:meth:`insert` for the learners in ``mask`` [B] only, on a compact copy of theirs."""
        ids = mask.nonzero().squeeze(1)  # [b]
        sub = self._subset(ids)
        pos_sub = sub.insert(x[ids], y[ids], validate=False)
        for name, buf in self._buffers.items():
            buf[ids] = sub._buffers[name]
        pos = torch.full((self.batch_size,), -1, dtype=torch.int64, device=x.device)
        pos[ids] = pos_sub
        return pos

    def _subset(self, ids: torch.Tensor) -> LLR:
        """A detached LLR holding copies of the memories ``ids`` [b] (same hyper-parameters)."""
        sub = copy.copy(self)  # shares the settings; buffers and caches are its own below
        sub._buffers = {name: buf[ids] for name, buf in self._buffers.items()}
        sub.batch_size = int(ids.numel())
        sub._ready = False
        sub._consts = {}
        sub._memo = None
        return sub

    @torch.no_grad()
    def add_to(
        self,
        indices: torch.Tensor,
        delta: torch.Tensor,
        low: float,
        high: float,
        valid: torch.Tensor | None = None,
        *,
        validate: bool = True,
    ) -> None:
        """Set update (spec §5.6): y_p ← clamp(y_p + Δ, low, high) once per distinct p.

        Args:
            indices: [B, m] int64 rows; entries < 0 are ignored.
            delta: [B, ℓ] (or [B] for ℓ = 1) increment per learner.
            low, high: clamp bounds of the updated rows.
            valid: [B, m] bool, which entries take part (default: ``indices >= 0``).
            validate: check the arguments (internal callers skip it).
        """
        if delta.dim() == 1:
            delta = delta[:, None]
        if validate:
            B = self.batch_size
            if not isinstance(indices, torch.Tensor) or indices.dtype != torch.int64:
                raise TypeError("indices must be an int64 tensor [B, m]")
            check_tensor("indices", indices, shape=(B, None))
            if bool((indices >= self.capacity).any()):
                raise ValueError(f"indices must lie in [-1, {self.capacity - 1}] (−1 = none)")
            check_tensor("delta", delta, shape=(B, self.out_dim), dtype=self.dtype)
            ops.check_bounds(low, high)
            if valid is not None:
                check_tensor("valid", valid, shape=tuple(indices.shape), dtype=torch.bool)
        if valid is None:
            valid = indices >= 0
        else:
            valid = valid & (indices >= 0)
        old = ops.gather_rows(self.outputs, indices.clamp(min=0))
        new = (old + delta[:, None, :]).clamp(low, high)
        # A row listed twice gathers the same old value and so writes the same new one: the set
        # semantics come for free, no de-duplication needed.
        ops.scatter_rows(self.outputs, indices.clamp(min=0), valid, new)

    @torch.no_grad()
    def add_rows(self, indices: torch.Tensor, delta: torch.Tensor, low: float, high: float) -> None:
        """:meth:`add_to` for rows that are all valid (indices [B, m] in [0, N), no mask), without
        validation or masks: what the learners' writes use once every memory is full."""
        if delta.dim() == 1:
            delta = delta[:, None]
        new = (ops.gather_rows(self.outputs, indices) + delta[:, None, :]).clamp(low, high)
        self.outputs.scatter_(1, indices[..., None].expand(-1, -1, self.out_dim), new)

    @torch.no_grad()
    def add_all(
        self, delta: torch.Tensor, low: float, high: float, *, validate: bool = True
    ) -> None:
        """Full-memory update (spec §5.6): y_i ← clamp(y_i + Δ_i, low, high) for all N rows.

        Args:
            delta: [B, N] (broadcast over ℓ) or [B, N, ℓ].
        """
        if delta.dim() == 2:
            delta = delta.unsqueeze(-1)
        if validate:
            check_tensor(
                "delta", delta, shape=(self.batch_size, self.capacity, None), dtype=self.dtype
            )
            if delta.shape[-1] not in (1, self.out_dim):
                raise ValueError(f"delta must have shape [B, N] or [B, N, {self.out_dim}]")
            ops.check_bounds(low, high)
        torch.clamp(self.outputs + delta, low, high, out=self.outputs)

    @torch.no_grad()
    def reset(self, mask: torch.Tensor | None = None) -> None:
        """Empty the memories of the learners in ``mask`` [B] bool (default all)."""
        if mask is None:
            mask = torch.ones(self.batch_size, dtype=torch.bool, device=self.count.device)
        self._ready = False
        keep = ~mask
        self.inputs.mul_(keep[:, None, None])
        self.outputs.mul_(keep[:, None, None])
        self.relevance.mul_(keep[:, None])
        self.count.mul_(keep)
        if self.search == "reference_tree":
            self.tree_inputs.mul_(keep[:, None, None])
            self.tree_count.mul_(keep)
            self.tree_pending.mul_(keep)

    # ------------------------------------------------------------------------------------------
    # Internals (shapes with an explicit M axis)
    # ------------------------------------------------------------------------------------------
    def _check_query(self, x: torch.Tensor) -> None:
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"x must be a torch.Tensor, got {type(x).__name__}")
        if x.dim() == 2:
            check_tensor("x", x, shape=(self.batch_size, self.in_dim), dtype=self.dtype)
        else:
            check_tensor("x", x, shape=(self.batch_size, None, self.in_dim), dtype=self.dtype)

    def _load_from_state_dict(self, *args, **kwargs):
        self._ready = False
        return super()._load_from_state_dict(*args, **kwargs)

    def _is_ready(self) -> bool:
        """Every memory is full and answers: count = N > min_samples for all learners (and, for
        the stale tree, every snapshot holds at least k rows, so that k_eff = k)."""
        if not self._ready:
            self._ready = self.capacity > self.min_samples and bool(
                (self.count >= self.capacity).all()
            )
            if self._ready and self.search == "reference_tree":
                self._ready = bool((self.tree_count >= self.k).all())
        return self._ready

    def _const(self, name: str, M: int, device) -> torch.Tensor:
        """Cached constant tensors of the ready state (all-valid masks, k_eff = k)."""
        key = (name, M, device)
        t = self._consts.get(key)
        if t is None:
            if name == "valid":
                t = torch.ones(1, 1, self.k, dtype=torch.bool, device=device).expand(
                    self.batch_size, M, self.k
                )
            else:
                t = torch.full((self.batch_size,), self.k, dtype=torch.int64, device=device)
            self._consts[key] = t
        return t

    def _arange(self, n: int, device) -> torch.Tensor:
        """Cached ``torch.arange(n)`` (row and slot numbers for the masks of the search)."""
        key = ("arange", n, device)
        t = self._consts.get(key)
        if t is None:
            t = self._consts[key] = torch.arange(n, device=device)
        return t

    def _search(self, q: torch.Tensor):
        """kNN over the filled rows (:func:`~dynamlac_torch.llr_ops.knn`, or its stale-tree
        form). q: [B, M, n] detached → (dist, idx, valid [B, M, k], k_eff [B])."""
        ready = self._is_ready()
        count = None if ready else self.count
        if count is not None:
            rows, slots = self._arange(self.capacity, q.device), self._arange(self.k, q.device)
        else:
            rows = slots = None
        if self.search == "reference_tree":
            dist, idx, valid, k_eff = ops.stale_knn(
                q,
                self.inputs,
                self.tree_inputs,
                self.k,
                count,
                None if ready else self.tree_count,
                self.min_samples,
                rows=rows,
                slots=slots,
            )
        else:
            dist, idx, valid, k_eff = ops.knn(
                q, self.inputs, self.k, count, self.min_samples, rows=rows, slots=slots
            )
        if ready:
            valid, k_eff = (
                self._const("valid", q.shape[1], q.device),
                self._const("k_eff", 0, q.device),
            )
        return dist, idx, valid, k_eff

    def _weights(self, dist: torch.Tensor, valid: torch.Tensor) -> torch.Tensor | None:
        """Row weights [..., k] from distances [..., k] (0 on invalid slots; None = all 1)."""
        if self.weighting == "uniform":
            return None if self._ready else valid.to(self.dtype)
        return ops.gaussian_weights(dist, valid, self.bandwidth_offset)

    def _fit(self, xk: torch.Tensor, yk: torch.Tensor, w: torch.Tensor):
        """:func:`~dynamlac_torch.llr_ops.ridge_fit` with this memory's λ and cached blocks."""
        blocks = self._blocks(xk.shape[:-2], xk.shape[-2], xk.device)
        return ops.ridge_fit(xk, yk, w, self.ridge, blocks=blocks)

    def _blocks(self, lead: tuple, rows: int, device, out_dim: int | None = None) -> tuple:
        """Cached :func:`~dynamlac_torch.llr_ops.fit_blocks` for leading shape ``lead`` (and
        ``out_dim`` targets, default ℓ)."""
        l = self.out_dim if out_dim is None else out_dim
        key = ("blocks", tuple(lead), rows, device, l)
        t = self._consts.get(key)
        if t is None:
            t = ops.fit_blocks(tuple(lead), rows, self.in_dim, l, self.ridge, self.dtype, device)
            if math.prod(lead) <= 4096:  # keep the cache small (grids of queries are not cached)
                self._consts[key] = t
        return t

    def _query(self, q: torch.Tensor, *, diagnostics: bool) -> LLRQuery:
        n = self.in_dim
        with torch.no_grad():
            qd = q.detach()
            dist, idx, valid, k_eff = self._search(qd)
            dense = self._ready  # set by the search: every slot valid
            xk = ops.gather_rows(self.inputs, idx)  # [B, M, k, n]
            yk = ops.gather_rows(self.outputs, idx)  # [B, M, k, ℓ]
            w = self._weights(dist, valid)
            beta, a, b = self._fit(xk, yk, w)
            slopes = beta[..., :n, :].transpose(-1, -2)  # [B, M, ℓ, n]
            bias = beta[..., n, :]
        # Only this product sees the live query: ∂value/∂q = slopes exactly (spec §5.3).
        value = (q.unsqueeze(-2) @ beta[..., :n, :]).squeeze(-2) + bias
        variance = mean_distance = None
        if diagnostics:
            with torch.no_grad():
                variance, mean_distance = ops.fit_diagnostics(
                    a, b, w, beta, dist, valid, k_eff, self.ridge
                )
        return LLRQuery(
            value, slopes, bias, idx, valid, dist, k_eff, variance, mean_distance, beta, dense
        )

    def _smooth(self, x, xk, idx, valid, dkk, neighbours: LLRQuery) -> None:
        """Neighbour smoothing on insertion (spec §5.5 step 2), in place on ``outputs``.

        x [B, n], xk [B, k, n], idx/valid [B, k] (valid None: all valid), dkk [B, k, k]
        pairwise distances in K.
        """
        n = self.in_dim
        vt = neighbours.valid if valid is None else valid
        xk1 = torch.cat([xk, self._blocks(xk.shape[:1], self.k, xk.device)[0]], dim=-1)
        if self.smoothing == "simultaneous":
            if self.weighting == "uniform":
                # All k refits are one fit on K with unit weights, which is exactly the fit of
                # the query at x that found K: reuse its β (masked-out learners write nothing).
                new = xk1 @ neighbours.beta  # [B, k, ℓ]
            else:
                # One fit per j ∈ K with weights centred on x_j (bandwidth from K's distances).
                vv = vt[:, None, :].expand(-1, self.k, -1)
                w = self._weights(dkk, vv)  # [B, k(j), k(i)]
                kk = self.k
                yk = ops.gather_rows(self.outputs, idx)
                beta, _, _ = self._fit(
                    xk[:, None].expand(-1, kk, -1, -1), yk[:, None].expand(-1, kk, -1, -1), w
                )  # [B, k, n+1, ℓ]
                new = (xk1.unsqueeze(-2) @ beta).squeeze(-2)
            ops.scatter_rows(self.outputs, idx, valid, new)
            return
        # Sequential (reference order): ascending row index, refit with the current outputs.
        big = torch.iinfo(idx.dtype).max
        order = torch.where(vt, idx, torch.full_like(idx, big)).argsort(dim=-1)
        idx_s = idx.gather(1, order)
        valid_s = vt.gather(1, order)
        if self.smoothing_solver == "triangular":
            new = self._sequential_solve(xk, xk1, vt, dkk, order, idx_s, valid_s)
            ops.scatter_rows(self.outputs, idx_s, valid_s, new)
            return
        xk1_s = xk1.gather(1, order[..., None].expand(-1, -1, n + 1))
        dkk_s = dkk.gather(1, order[..., None].expand(-1, -1, self.k))  # rows j sorted
        for j in range(self.k):
            yk = ops.gather_rows(self.outputs, idx)
            w = self._weights(dkk_s[:, j, :], vt)  # [B, k]
            beta, _, _ = self._fit(xk, yk, w)  # [B, n+1, ℓ]
            new = xk1_s[:, j : j + 1, :] @ beta  # [B, 1, ℓ]
            ops.scatter_rows(self.outputs, idx_s[:, j : j + 1], valid_s[:, j : j + 1], new)

    def _sequential_solve(self, xk, xk1, vt, dkk, order, idx_s, valid_s) -> torch.Tensor:
        """The sequential smoothing's new outputs [B, k, ℓ] in processing order, as one
        triangular solve (``smoothing_solver="triangular"``; shapes as in :meth:`_smooth`,
        ``order`` [B, k] the processing order, ``idx_s``/``valid_s`` sorted by it).

        Refit j's value is h_j·y with h_j = [x_j, 1]·(AᵀA + λI)⁻¹AᵀW_j, the fit of unit targets
        (the identity) under refit j's weights. In processing order the refits that come before
        j have already written their rows, which gives (I − L)·y' = (H − L)·y.
        """
        B, k = self.batch_size, self.k
        key = ("eye", k, xk.device)  # built once: this runs on every planning insertion
        eye = self._consts.get(key)
        if eye is None:
            eye = self._consts[key] = torch.eye(k, dtype=self.dtype, device=xk.device)
        w = self._weights(dkk, vt[:, None, :].expand(-1, k, -1))  # [B, k(j), k(i)] or None
        if w is None:  # unit weights on all k rows: one fit serves every j
            s, _, _ = ops.ridge_fit(
                xk,
                eye.expand(B, k, k),
                None,
                self.ridge,
                blocks=self._blocks((B,), k, xk.device, k),
            )  # [B, n+1, k]
            hat = xk1 @ s  # [B, k(j), k(i)]
        else:
            s, _, _ = ops.ridge_fit(
                xk[:, None].expand(-1, k, -1, -1),
                eye.expand(B, k, k, k),
                w,
                self.ridge,
                blocks=self._blocks((B, k), k, xk.device, k),
            )  # [B, k(j), n+1, k(i)]
            hat = (xk1.unsqueeze(-2) @ s).squeeze(-2)
        hat = hat.gather(1, order[..., None].expand(-1, -1, k)).gather(
            2, order[:, None, :].expand(-1, k, -1)
        )  # rows and columns in processing order
        hat = torch.where(valid_s[..., None], hat, eye)  # a slot that is not written keeps y
        lower = hat.tril(-1)
        y = ops.gather_rows(self.outputs, idx_s)  # [B, k, ℓ]
        return torch.linalg.solve_triangular(
            eye - lower, (hat - lower) @ y, upper=False, unitriangular=True
        )


def _squeeze_query(res: LLRQuery) -> LLRQuery:
    """Drop the M = 1 axis of an internal [B, 1, ...] result."""
    return res.select(0)
