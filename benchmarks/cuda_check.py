"""The one GPU script: batched LLR and a Dyna planning update on CUDA against CPU float64.

1. Correctness. Full critic-size (N 2000, n 2, k 20, uniform) and model-size (N 100, n 3, k 10,
   Gaussian, with diagnostics) memories at B = 256: a query and 20 insertions on the device and
   on the CPU from the same state; prints the largest differences and whether the neighbour sets
   agree. Then Dyna-SAC and Dyna-MLAC learners (B = 64, full memories, a model trained on one
   real episode, built on the CPU exactly as ``benchmarks/planning.py`` does) are copied to the
   device and run 50 planning updates on both; prints the largest differences in the memories.
2. Throughput. µs per learner per query, insertion and planning update for B ∈ {256, 4096}
   (the B = 4096 learners tile the B = 256 ones), float64 and float32, next to the CPU float64
   number for B = 256 measured in the same run.

    python benchmarks/cuda_check.py [--device cuda] [--out benchmarks/results/cuda_check.md]

``--device cpu --batches 4 8 --base 4 --check 4`` is a small dry run of the same script (every
difference is then exactly 0); the tests run it.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine, print_table, write_atomic  # noqa: E402
from llr import SIZES, full_memory  # noqa: E402
from planning import planner_for  # noqa: E402

from dynamlac_torch.learner import ActorCriticLearner  # noqa: E402
from dynamlac_torch.params import get_preset  # noqa: E402
from dynamlac_torch.planning import DynaPlanner  # noqa: E402
from dynamlac_torch.trainers.trainer import env_reward_fn  # noqa: E402


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def per_call_us(fn, device: torch.device, reps: int = 20) -> float:
    fn()
    sync(device)
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    sync(device)
    return (time.perf_counter() - t0) / reps * 1e6


def moved(mem, device, dtype):
    # .to() moves and casts the buffers and drops the memory's caches (LLR._apply).
    return copy.deepcopy(mem).to(device=device, dtype=dtype)


def llr_correctness(device: torch.device, B: int) -> list[list]:
    rows = []
    for name, size in SIZES.items():
        cpu = full_memory(B, size, torch.float64)
        dev = moved(cpu, device, torch.float64)
        g = torch.Generator().manual_seed(3)
        n, l = size["in_dim"], size["out_dim"]
        x = torch.rand(B, n, generator=g, dtype=torch.float64) * 20 - 10
        diag = name == "model"
        qc, qd = cpu.query(x, diagnostics=diag), dev.query(x.to(device), diagnostics=diag)
        same_knn = torch.equal(qc.indices, qd.indices.cpu())
        err_v = (qc.value - qd.value.cpu()).abs().max().item()
        err_j = (qc.slopes - qd.slopes.cpu()).abs().max().item()
        for _ in range(20):
            xi = torch.rand(B, n, generator=g, dtype=torch.float64) * 20 - 10
            yi = torch.randn(B, l, generator=g, dtype=torch.float64)
            pc, pd = cpu.insert(xi, yi), dev.insert(xi.to(device), yi.to(device))
            same_knn &= torch.equal(pc, pd.cpu())
        err_mem = (cpu.outputs - dev.outputs.cpu()).abs().max().item()
        rows.append([f"LLR {name}", B, same_knn, f"{err_v:.1e}", f"{err_j:.1e}", f"{err_mem:.1e}"])
    return rows


def planner_on(device: torch.device, cpu_planner: DynaPlanner, algo: str, dtype, tile: int = 1):
    """A copy of ``cpu_planner``'s learners (tiled ``tile`` times) and rollouts on ``device``."""
    preset = get_preset(algo)
    src = cpu_planner.learner
    B = src.num_learners * tile
    seeds = list(src.seeds) * tile
    learner = ActorCriticLearner(
        B,
        preset.rule,
        preset.learner,
        seeds,
        u_max=src.u_max,
        use_model=True,
        dtype=dtype,
        device=device,
    )
    state = src.state_dict()
    for k, v in state.items():
        if isinstance(v, torch.Tensor):
            v = v.repeat(tile, *([1] * (v.dim() - 1))) if v.dim() else v
            state[k] = v.to(device=device, dtype=dtype if v.is_floating_point() else v.dtype)
    state["_extra_state"] = learner.get_extra_state()  # fresh noise streams, same seeds
    learner.load_state_dict(state)
    from dynamlac_torch.envs import PendulumSwingUpEnv

    env = PendulumSwingUpEnv(1, src.u_max)
    planner = DynaPlanner(
        learner, preset.planner, env_reward_fn(env), env.observation_low, env.observation_high
    )
    return planner


def planning_correctness(device: torch.device, B: int) -> list[list]:
    rows = []
    for algo in ("dyna_sac", "dyna_mlac"):
        cpu = planner_for(algo, list(range(B)))
        ref = planner_on(torch.device("cpu"), cpu, algo, torch.float64)
        dev = planner_on(device, cpu, algo, torch.float64)
        for _ in range(50):
            ref.step()
            dev.step()
        errs = [
            (ref.learner.state_dict()[k] - dev.learner.state_dict()[k].cpu()).abs().max().item()
            for k in ("actor.llr.outputs", "critic.llr.outputs")
        ]
        same = torch.equal(ref.learner.critic.llr.inputs, dev.learner.critic.llr.inputs.cpu())
        rows.append([f"planning {algo}", B, same, "–", "–", f"{max(errs):.1e}"])
    return rows


def llr_us(B: int, size: dict, device: torch.device, dtype, reps: int) -> list[str]:
    """µs per learner of one query and one insertion on a full memory of ``size``."""
    mem = moved(full_memory(B, size, torch.float64), device, dtype)
    n, l = size["in_dim"], size["out_dim"]
    x = (torch.rand(B, n, dtype=torch.float64) * 20 - 10).to(device, dtype)
    y = torch.randn(B, l, dtype=torch.float64).to(device, dtype)
    return [
        f"{per_call_us(lambda: mem.query(x), device, reps) / B:.2f}",
        f"{per_call_us(lambda: mem.insert(x, y), device, reps) / B:.2f}",
    ]


def throughput(device: torch.device, batches: list[int], base: int) -> list[list]:
    """Rows per (dtype, B); the learners of every B tile ``base`` learners built on the CPU."""
    cpu = torch.device("cpu")
    cpu_plan = {a: planner_for(a, list(range(base))) for a in ("dyna_sac", "dyna_mlac")}
    runs = [(device, dt, B) for dt in (torch.float64, torch.float32) for B in batches]
    runs.append((cpu, torch.float64, base))  # the CPU reference, same run
    rows = []
    for dev, dtype, B in runs:
        reps = 5 if dev.type == "cpu" else 20
        cells = [f"{str(dtype).replace('torch.', '')} {dev.type}", B]
        for size in SIZES.values():
            cells += llr_us(B, size, dev, dtype, reps)
        for algo, cp in cpu_plan.items():
            p = planner_on(dev, cp, algo, dtype, tile=B // base)
            cells.append(f"{per_call_us(p.step, dev, reps) / B:.2f}")
        rows.append(cells)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--batches", type=int, nargs="+", default=[256, 4096], help="throughput B")
    ap.add_argument("--base", type=int, default=256, help="learners built on the CPU (tiled)")
    ap.add_argument("--check", type=int, default=64, help="learners of the planning check")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if any(B % args.base for B in args.batches):
        raise SystemExit(f"--batches must be multiples of --base {args.base}")
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise SystemExit("--device cuda: no CUDA device here (use --device cpu for a dry run)")
    torch.set_num_threads(1)
    where = machine() + (f", {torch.cuda.get_device_name(device)}" if device.type == "cuda" else "")
    text = print_table(
        f"{device} vs CPU float64 ({where})",
        [
            "check",
            "B",
            "same neighbours / inputs",
            "max |Δ value|",
            "max |Δ slopes|",
            "max |Δ memory|",
        ],
        llr_correctness(device, args.base) + planning_correctness(device, args.check),
    )
    text += "\n" + print_table(
        f"Throughput on {device}, µs per learner",
        [
            "dtype",
            "B",
            "critic query",
            "critic insert",
            "model query",
            "model insert",
            "Dyna-SAC update",
            "Dyna-MLAC update",
        ],
        throughput(device, args.batches, args.base),
    )
    if args.out:
        write_atomic(args.out, text)


if __name__ == "__main__":
    main()
