"""LLR query and insert cost per learner: one batched memory vs B one-learner memories in a loop.

Sizes: the critic's (N = 2000, n = 2, ℓ = 1, k = 20, uniform) and the model's (N = 100, n = 3,
ℓ = 2, k = 10, Gaussian), full memories, float64 and float32, B ∈ {1, 32, 256}. The baseline
("loop") is B separate one-learner LLRs queried one after the other, measured in the same run.

    python benchmarks/llr.py [--out benchmarks/results/llr.md] [--batch 1 32 256]
"""

from __future__ import annotations

import argparse
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine, print_table, time_per_call  # noqa: E402

from dynamlac_torch import LLR  # noqa: E402

SIZES = {
    "critic": dict(capacity=2000, in_dim=2, out_dim=1, k=20, weighting="uniform"),
    "model": dict(capacity=100, in_dim=3, out_dim=2, k=10, weighting="gaussian"),
}


def full_memory(B: int, size: dict, dtype, seed: int = 0) -> LLR:
    g = torch.Generator().manual_seed(seed)
    m = LLR(B, dtype=dtype, **size)
    N = size["capacity"]
    m.inputs.copy_(torch.rand(B, N, size["in_dim"], generator=g, dtype=torch.float64) * 20 - 10)
    m.outputs.copy_(torch.randn(B, N, size["out_dim"], generator=g, dtype=torch.float64))
    m.relevance.copy_(torch.rand(B, N, generator=g, dtype=torch.float64))
    m.count.fill_(N)
    return m


def bench(B: int, name: str, dtype, loop: bool) -> tuple[float, float]:
    size = SIZES[name]
    n, l = size["in_dim"], size["out_dim"]
    g = torch.Generator().manual_seed(1)
    mems = (
        [full_memory(1, size, dtype, seed=i) for i in range(B)]
        if loop
        else [full_memory(B, size, dtype)]
    )
    bs = 1 if loop else B
    xs = [
        (torch.rand(bs, n, generator=g, dtype=torch.float64) * 20 - 10).to(dtype) for _ in range(2)
    ]
    x = xs[0]
    y = torch.randn(bs, l, generator=g, dtype=torch.float64).to(dtype)

    def query():
        # Two query sets in turn: asking again at the last points of an unchanged memory would
        # time the memory's memo of its last answer instead of a search and a fit.
        for q in xs:
            for m in mems:
                m.query(q, diagnostics=name == "model")

    def insert():
        for m in mems:
            m.insert(x, y)

    return time_per_call(query) / (2 * B) * 1e6, time_per_call(insert) / B * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 32, 256])
    ap.add_argument("--out", default=None, help="also write the table (markdown) here")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    for name in SIZES:
        for dtype in (torch.float64, torch.float32):
            for B in args.batch:
                qb, ib = bench(B, name, dtype, loop=False)
                ql, il = bench(B, name, dtype, loop=True)
                rows.append(
                    [
                        name,
                        str(dtype).replace("torch.", ""),
                        B,
                        f"{qb:.1f}",
                        f"{ql:.1f}",
                        f"{ql / qb:.1f}x",
                        f"{ib:.1f}",
                        f"{il:.1f}",
                        f"{il / ib:.1f}x",
                    ]
                )
    print_table(
        f"LLR µs per learner ({machine()})",
        [
            "memory",
            "dtype",
            "B",
            "query batched",
            "query loop",
            "speed-up",
            "insert batched",
            "insert loop",
            "speed-up",
        ],
        rows,
        out=args.out,
    )


if __name__ == "__main__":
    main()
