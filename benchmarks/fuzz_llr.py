"""Fuzz the LLR memory: random sizes, duplicate, collinear and extreme-but-finite samples.

Counts NaN/inf in every output of queries, inserts and updates for finite inputs (it must be 0:
variance and mean distance are +inf by definition when a memory cannot answer, and are checked
to be never NaN). Every batched call counts B operations.

    python benchmarks/fuzz_llr.py [--ops 1000000] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import torch

from dynamlac_torch import LLR

KINDS = ("normal", "duplicates", "collinear", "extreme", "tiny")


def sample(g: torch.Generator, kind: int, B: int, n: int, state: dict) -> torch.Tensor:
    name = KINDS[kind]
    if name == "normal":
        return torch.randn(B, n, generator=g, dtype=torch.float64)
    if name == "duplicates":
        if "dup" not in state or torch.rand(1, generator=g).item() < 0.1:
            state["dup"] = torch.randn(B, n, generator=g, dtype=torch.float64)
        return state["dup"].clone()
    if name == "collinear":
        t = torch.randn(B, 1, generator=g, dtype=torch.float64)
        return t * torch.linspace(1, 2, n, dtype=torch.float64)
    if name == "extreme":
        mag = 10.0 ** torch.randint(-12, 100, (B, 1), generator=g).double()
        return torch.randn(B, n, generator=g, dtype=torch.float64) * mag
    return 1e-12 * torch.randn(B, n, generator=g, dtype=torch.float64)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--ops", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    g = torch.Generator().manual_seed(args.seed)
    ops = bad = 0
    t0 = time.time()
    counts = {"query": 0, "insert": 0, "update": 0}
    while ops < args.ops:
        B = int(torch.randint(1, 65, (1,), generator=g))
        N = int(torch.randint(2, 120, (1,), generator=g))
        n = int(torch.randint(1, 4, (1,), generator=g))
        l = int(torch.randint(1, 3, (1,), generator=g))
        k = int(torch.randint(2, N + 1, (1,), generator=g))
        m = LLR(
            B,
            N,
            n,
            l,
            k,
            weighting=("uniform", "gaussian")[int(torch.randint(0, 2, (1,), generator=g))],
            smoothing=("simultaneous", "sequential")[int(torch.randint(0, 2, (1,), generator=g))],
        )
        kind = int(torch.randint(0, len(KINDS), (1,), generator=g))
        state: dict = {}
        for _ in range(int(torch.randint(5, 3 * N, (1,), generator=g))):
            x = sample(g, kind, B, n, state)
            y = torch.randn(B, l, generator=g, dtype=torch.float64) * 100
            mask = torch.rand(B, generator=g) < 0.9
            pos = m.insert(x, y, mask)
            q = m.query(
                sample(g, kind, B, n, state).unsqueeze(1).expand(-1, 2, -1).contiguous(),
                diagnostics=True,
            )
            m.add_to(
                torch.cat([q.indices[:, 0], pos[:, None]], 1),
                torch.randn(B, l, generator=g, dtype=torch.float64),
                -1e6,
                1e6,
            )
            bad += int((~torch.isfinite(q.value)).sum() + (~torch.isfinite(q.slopes)).sum())
            bad += int(torch.isnan(q.variance).sum() + torch.isnan(q.mean_distance).sum())
            bad += int((~torch.isfinite(m.outputs)).sum() + (~torch.isfinite(m.relevance)).sum())
            counts["insert"] += B
            counts["query"] += 2 * B
            counts["update"] += B
            ops += 4 * B
    print(
        f"{ops} operations ({counts}) in {time.time() - t0:.0f} s; "
        f"non-finite outputs for finite inputs: {bad}"
    )
    raise SystemExit(1 if bad else 0)


if __name__ == "__main__":
    main()
