"""What ``torch.compile`` does for the hot paths: speed, compile time, and whether it is exact.

Each row compiles one piece (``torch.compile(fn, dynamic=False)``, backend ``--backend``) and
runs it next to the eager function in the same run, on the same inputs:

* the whole Dyna planning update (``DynaPlanner.step``) for Dyna-SAC and Dyna-MLAC on full
  memories: two planners built identically, one stepped eagerly and one through the compiled
  step for ``--updates`` updates, then every memory buffer and the rollout state compared;
* the process model's trust diagnostics (:func:`~dynamlac_torch.llr_ops.fit_diagnostics`, the
  largest block of small ops of a planning update that has no search or host read in it), on
  one planning update's fit;
* the plant's RK4 control period (:func:`~dynamlac_torch.envs.rk4_step`, 10 sub-steps, ≈ 500
  pointwise ops — the real step's largest part that is not the learner).

"first call" is the wall time of the first compiled call (tracing + code generation + the call);
the compiled time is measured after ``--updates`` warm-up calls, so recompilations are paid by
then. "bit-identical" compares against the eager result on the same inputs; "largest difference" is
the largest absolute difference. The learning curves are only unchanged if the results are.

    python benchmarks/compile.py [--batch 32] [--updates 50] [--out benchmarks/results/compile.md]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine, print_table, time_per_call  # noqa: E402


def compare(eager_out, compiled_out) -> tuple[bool, float]:
    """(all tensors equal bit for bit, largest absolute difference) over two tensor lists."""
    same = all(torch.equal(a, b) for a, b in zip(eager_out, compiled_out, strict=True))
    diff = max(float((a - b).abs().max()) for a, b in zip(eager_out, compiled_out, strict=True))
    return same, diff


def compiled_row(name: str, per: int, eager_fn, compiled_fn, outputs, warmup: int) -> list:
    """Time ``eager_fn`` and ``compiled_fn`` (no arguments), per ``per`` units; ``outputs()`` →
    (eager tensors, compiled tensors) after ``warmup`` calls of each."""
    t0 = time.perf_counter()
    compiled_fn()
    first = time.perf_counter() - t0
    eager_fn()
    for _ in range(warmup - 1):
        eager_fn()
        compiled_fn()
    same, diff = compare(*outputs())
    te = time_per_call(eager_fn) / per * 1e6
    tc = time_per_call(compiled_fn) / per * 1e6
    return [name, f"{te:.1f}", f"{tc:.1f} ({te / tc:.2f}x)", f"{first:.1f}", same, f"{diff:.3g}"]


def planner_state(planner) -> list[torch.Tensor]:
    """Every buffer a planning update writes: the memories, their relevances and the rollout
    state (simulated updates leave the critic's traces alone)."""
    lrn = planner.learner
    out = [planner.state, planner.steps.to(planner.state.dtype)]
    for m in (lrn.actor.llr, lrn.critic.llr, lrn.model.llr):
        out += [m.inputs, m.outputs, m.relevance]
    return out


def planning_row(algo: str, B: int, updates: int, backend: str) -> list:
    from planning import planner_for

    eager = planner_for(algo, list(range(B)))
    other = planner_for(algo, list(range(B)))  # built the same way: same seeds, same memories
    step = torch.compile(other.step, dynamic=False, backend=backend)
    return compiled_row(
        f"{algo} planning update (DynaPlanner.step), µs per learner",
        B,
        eager.step,
        step,
        lambda: (planner_state(eager), planner_state(other)),
        updates,
    )


def diagnostics_row(B: int, updates: int, backend: str) -> list:
    from planning import planner_for

    from dynamlac_torch import llr_ops as ops

    planner = planner_for("dyna_mlac", list(range(B)))
    m = planner.learner.model.llr
    x = torch.cat([planner.state, torch.zeros(B, 1, dtype=m.dtype)], dim=-1)[:, None]
    with torch.no_grad():
        # The memories are full: every row answers (count None), every weight is Gaussian.
        assert bool((m.count >= m.capacity).all()), "planner_for fills the memories"
        dist, idx, _, _ = ops.knn(x, m.inputs, m.k)
        valid = torch.ones_like(dist, dtype=torch.bool)
        k_eff = torch.full((B,), m.k, dtype=torch.int64)
        w = ops.gaussian_weights(dist, valid, m.bandwidth_offset)
        xk, yk = ops.gather_rows(m.inputs, idx), ops.gather_rows(m.outputs, idx)
        beta, a, b = ops.ridge_fit(xk, yk, w, m.ridge)
    args = (a, b, w, beta, dist, valid, k_eff, m.ridge)
    fn = torch.compile(ops.fit_diagnostics, dynamic=False, backend=backend)
    res = {}

    def eager():
        res["eager"] = ops.fit_diagnostics(*args)

    def compiled():
        res["compiled"] = fn(*args)

    return compiled_row(
        "model trust diagnostics (llr_ops.fit_diagnostics), µs per batch",
        1,
        eager,
        compiled,
        lambda: (res["eager"], res["compiled"]),
        updates,
    )


def rk4_row(B: int, updates: int, backend: str, checks: int = 1000) -> list:
    from dynamlac_torch.envs import PendulumSwingUpEnv, rk4_step

    env = PendulumSwingUpEnv.hard(B)
    g = torch.Generator().manual_seed(0)
    span = torch.tensor([4.0, 40.0], dtype=torch.float64)  # rad, rad/s: beyond every swing-up

    def inputs():
        s = (torch.rand(B, 2, generator=g, dtype=torch.float64) * 2 - 1) * span
        u = (torch.rand(B, 1, generator=g, dtype=torch.float64) * 2 - 1) * 3.0
        return s, u, env.constants, env.dt, env.substeps

    args = inputs()
    fn = torch.compile(rk4_step, dynamic=False, backend=backend)

    def outputs():  # one batch rarely shows a difference: compare ``checks`` batches
        batches = [inputs() for _ in range(checks)]
        return [rk4_step(*a) for a in batches], [fn(*a) for a in batches]

    return compiled_row(
        f"plant RK4 control period (rk4_step), µs per batch; {checks} batches compared",
        1,
        lambda: rk4_step(*args),
        lambda: fn(*args),
        outputs,
        updates,
    )


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--updates", type=int, default=50, help="warm-up calls before comparing")
    ap.add_argument("--backend", default="inductor", help="torch.compile backend")
    ap.add_argument("--rows", nargs="+", default=["dyna_sac", "dyna_mlac", "diagnostics", "rk4"])
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if args.updates < 1:
        raise SystemExit(f"--updates must be >= 1, got {args.updates}")
    if args.batch < 1:
        raise SystemExit(f"--batch must be >= 1, got {args.batch}")
    backends = torch._dynamo.list_backends(exclude_tags=())
    if args.backend not in backends:
        raise SystemExit(f"--backend must be one of {backends}, got {args.backend!r}")
    torch.set_num_threads(1)
    builders = {
        "dyna_sac": lambda: planning_row("dyna_sac", args.batch, args.updates, args.backend),
        "dyna_mlac": lambda: planning_row("dyna_mlac", args.batch, args.updates, args.backend),
        "diagnostics": lambda: diagnostics_row(args.batch, args.updates, args.backend),
        "rk4": lambda: rk4_row(args.batch, args.updates, args.backend),
    }
    unknown = sorted(set(args.rows) - set(builders))
    if unknown:
        raise SystemExit(f"--rows: unknown {unknown}; choose from {sorted(builders)}")
    rows = []
    for r in args.rows:
        # Each piece starts from an empty compile cache: the Dyna-SAC and Dyna-MLAC rows compile
        # the same code object (DynaPlanner.step), whose recompilation budget is shared.
        torch._dynamo.reset()
        rows.append(builders[r]())
    print_table(
        f"torch.compile (backend {args.backend}), B = {args.batch} ({machine()})",
        [
            "piece",
            "eager",
            "compiled (eager ÷ compiled)",
            "first call [s]",
            "bit-identical",
            "largest difference",
        ],
        rows,
        out=args.out,
    )


if __name__ == "__main__":
    main()
