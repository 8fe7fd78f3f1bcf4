"""Per-learner, counter-keyed Gaussian noise streams (spec §12).

Rule (so results can be reproduced from the seeds alone): draw number c (0-based) of stream s
for a learner with seed σ is

    z(σ, s, c) = torch.randn(BLOCK, dtype=float64, generator=G)[c mod BLOCK]
    with G = torch.Generator("cpu").manual_seed(splitmix64(σ, s, c // BLOCK)),

BLOCK = 1024. It depends only on (seed, stream, counter) — never on B, on the other learners or
on their seeds — and costs one Python call per learner per 1024 draws. The global torch RNG is
never used. Stream ids: 0 = ``act`` (one draw per real control step), 1 = ``plan`` (one draw
per planning iteration, drawn even when the iteration is skipped).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

__all__ = ["ACT_STREAM", "PLAN_STREAM", "NoiseStream", "splitmix64"]

ACT_STREAM = 0
PLAN_STREAM = 1
BLOCK = 1024
_MASK64 = (1 << 64) - 1


def splitmix64(seed: int, stream: int, block: int) -> int:
    """Mix (seed, stream, block) into a 63-bit generator seed (SplitMix64 finaliser)."""
    z = seed * 0x9E3779B97F4A7C15 + stream * 0xBF58476D1CE4E5B9 + block * 0x94D049BB133111EB
    z &= _MASK64
    for _ in range(2):
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9 & _MASK64
        z = (z ^ (z >> 27)) * 0x94D049BB133111EB & _MASK64
        z ^= z >> 31
    return z >> 1


class NoiseStream:
    """B independent N(0, 1) streams sharing one draw counter (learners draw in lock-step).

    Args:
        seeds: B integer seeds (≥ 0).
        stream: stream id (``ACT_STREAM`` or ``PLAN_STREAM``).
        dtype, device: of the returned draws.
    """

    def __init__(
        self,
        seeds: Sequence[int],
        stream: int,
        *,
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
    ) -> None:
        self.seeds = [int(s) for s in seeds]
        if any(s < 0 for s in self.seeds):
            raise ValueError(f"seeds must be integers >= 0, got {self.seeds}")
        self.stream = int(stream)
        self.dtype = dtype
        self.device = torch.device(device) if device is not None else torch.device("cpu")
        self.counter = 0
        self._block_id = -1
        self._block: torch.Tensor | None = None

    def _fill(self, block_id: int) -> None:
        rows = []
        for seed in self.seeds:
            g = torch.Generator("cpu").manual_seed(splitmix64(seed, self.stream, block_id))
            rows.append(torch.randn(BLOCK, dtype=torch.float64, generator=g))
        self._block = torch.stack(rows).to(device=self.device, dtype=self.dtype)
        self._block_id = block_id

    def to(self, *, dtype: torch.dtype | None = None, device=None) -> NoiseStream:
        """Return later draws in ``dtype`` on ``device`` (the counter is kept: same numbers)."""
        if dtype is not None:
            self.dtype = dtype
        if device is not None:
            self.device = torch.device(device)
        self._block_id, self._block = -1, None
        return self

    def next(self) -> torch.Tensor:
        """The next draw for every learner: [B] (advances the counter)."""
        block_id, offset = divmod(self.counter, BLOCK)
        if block_id != self._block_id:
            self._fill(block_id)
        self.counter += 1
        return self._block[:, offset]

    def state_dict(self) -> dict:
        return {"counter": self.counter, "seeds": list(self.seeds), "stream": self.stream}

    def load_state_dict(self, state: dict) -> None:
        if list(state["seeds"]) != self.seeds or int(state["stream"]) != self.stream:
            raise ValueError("noise stream checkpoint belongs to other seeds or another stream")
        self.counter = int(state["counter"])
