"""Profiles of the hot paths: where one planning update and one real control step spend time.

For each hot path (a Dyna-SAC and a Dyna-MLAC planning update on full memories, as in
``planning.py``; a SAC and an MLAC real step — env step + learner update — in their first
episodes, as in ``control_step.py``'s plain loop) it prints:

* the op profile (``torch.profiler``, CPU): µs per update spent in the neighbour search
  (``cdist`` + ``topk``), in the fits (``lstsq``, and ``solve`` of the trust diagnostics), and in
  everything else, then the ops with the most self time, with their calls per update;
* the dispatched aten ops per update (counted with a ``TorchDispatchMode``, no profiler);
* with ``--python`` and pyinstrument installed, the Python call tree of the planning updates.

The profiler's own cost per op inflates the many small ops: read the shares, not the sums.

    python benchmarks/profiles.py [--batch 32] [--python] [--out benchmarks/results/profiles.md]
"""

from __future__ import annotations

import argparse
import os
import sys
from collections import Counter

import torch
from torch.profiler import ProfilerActivity, profile
from torch.utils._python_dispatch import TorchDispatchMode

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine, write_atomic  # noqa: E402

SEARCH = ("aten::cdist", "aten::_cdist_forward", "aten::topk")
FITS = ("aten::linalg_lstsq", "aten::linalg_solve", "aten::linalg_solve_ex")


def _outermost_total(events, names) -> float:
    """Total CPU time (children included) of the calls of ``names`` not nested in another one
    of them: an op and the ops it calls (lstsq's copies and per-matrix selects) counted once."""
    total = 0.0
    for e in events:
        if e.name in names:
            parent = e.cpu_parent
            while parent is not None and parent.name not in names:
                parent = parent.cpu_parent
            if parent is None:
                total += e.cpu_time_total
    return total


class _CountOps(TorchDispatchMode):
    def __init__(self) -> None:
        super().__init__()
        self.ops: Counter = Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        self.ops[func.overloadpacket.__name__] += 1
        return func(*args, **(kwargs or {}))


def planning_update(algo: str, B: int):
    from planning import planner_for

    planner = planner_for(algo, list(range(B)))
    return planner.step


def control_step(algo: str, B: int):
    from dynamlac_torch.envs import PendulumSwingUpEnv
    from dynamlac_torch.learner import ActorCriticLearner
    from dynamlac_torch.params import get_preset

    preset = get_preset(algo)
    env = PendulumSwingUpEnv(B, 1.5)
    learner = ActorCriticLearner(B, preset.rule, preset.learner, range(B), u_max=1.5)
    state = {"td": env.reset()}

    def step():
        td = state["td"]
        a, _, eps = learner.act(td["observation"])
        td["action"] = a
        nxt = env.step(td)["next"]
        learner.update(td["observation"], a, eps, nxt["reward"], nxt["observation"], nxt["done"])
        state["td"] = env.reset() if bool(nxt["done"].all()) else nxt.clone()

    return step


def op_profile(fn, updates: int, top: int) -> list[str]:
    """Markdown lines: the parts table and the top ops by self time, per update of ``fn``."""
    for _ in range(20):
        fn()
    with _CountOps() as counter:
        fn()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(updates):
            fn()
    events = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in events)
    search = _outermost_total(prof.events(), SEARCH)
    fits = _outermost_total(prof.events(), FITS)
    other = total - search - fits
    lines = [
        f"profiled total {total / updates:.0f} µs per update; dispatched aten ops per update: "
        f"{sum(counter.ops.values())}",
        "",
        "| part | µs per update | share |",
        "|---|---|---|",
    ]
    for name, t in (
        ("neighbour search (cdist + topk)", search),
        ("fits (lstsq, solve)", fits),
        ("everything else", other),
    ):
        lines.append(f"| {name} | {t / updates:.0f} | {t / total:.0%} |")
    lines += [
        "",
        "| op (self time) | calls per update | µs per update | share |",
        "|---|---|---|---|",
    ]
    for e in sorted(events, key=lambda e: -e.self_cpu_time_total)[:top]:
        lines.append(
            f"| `{e.key}` | {e.count / updates:.1f} | {e.self_cpu_time_total / updates:.1f} | "
            f"{e.self_cpu_time_total / total:.1%} |"
        )
    return lines


def python_tree(fn, updates: int) -> list[str]:
    """Markdown lines: pyinstrument's call tree of ``updates`` calls of ``fn``."""
    try:
        from pyinstrument import Profiler
    except ImportError:
        return ["(pyinstrument not installed: `pip install pyinstrument`)"]
    for _ in range(20):
        fn()
    prof = Profiler(interval=0.0002)
    prof.start()
    for _ in range(updates):
        fn()
    prof.stop()
    text = prof.output_text(unicode=False, color=False, show_all=False)
    return ["```", *text.strip("\n").splitlines(), "```"]


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--updates", type=int, default=50, help="profiled updates per hot path")
    ap.add_argument("--top", type=int, default=12, help="ops listed per hot path")
    ap.add_argument("--python", action="store_true", help="add pyinstrument call trees")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if args.batch < 1 or args.updates < 1 or args.top < 1:
        raise SystemExit("--batch, --updates and --top must be >= 1")
    torch.set_num_threads(1)
    out = [f"# Profiles of the hot paths (B = {args.batch}; {machine()})", ""]
    paths = [
        ("Dyna-SAC planning update (full memories)", planning_update, "dyna_sac"),
        ("Dyna-MLAC planning update (full memories)", planning_update, "dyna_mlac"),
        ("SAC real control step (env step + update, first episodes)", control_step, "sac"),
        ("MLAC real control step (env step + update, first episodes)", control_step, "mlac"),
    ]
    for title, build, algo in paths:
        fn = build(algo, args.batch)
        lines = op_profile(fn, args.updates, args.top)
        out += [f"## {title}", "", *lines, ""]
        if args.python and build is planning_update:
            out += ["Python call tree (pyinstrument):", "", *python_tree(fn, args.updates), ""]
        print(f"profiled: {title}", file=sys.stderr, flush=True)
    text = "\n".join(out)
    print(text)
    if args.out:
        write_atomic(args.out, text)


if __name__ == "__main__":
    main()
