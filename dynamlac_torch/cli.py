"""The ``dynamlac`` command: train, sweep, plot, report, show, demo.

Examples::

    dynamlac train --algo dyna-mlac --setting hard --updates 16 --seeds 8 --episodes 60 --out runs/a
    dynamlac sweep fig2a --quick --seeds 4 --jobs 2 --out runs/fig2a
    dynamlac plot runs/fig2a && dynamlac report runs/fig2a
    dynamlac show runs/a
"""

from __future__ import annotations

import argparse
import json
import sys

import torch

from .numerics import set_reproducible_numerics

ALGOS = ("sac", "mlac", "dyna-sac", "dyna-mlac", "standard-ac", "torchrl-soft-ac", "torchrl-td3")


def _override(text: str) -> tuple[str, object]:
    """argparse type: ``NAME=VALUE``; VALUE is read as JSON (numbers, lists, true/false, null),
    otherwise kept as a string."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return name, json.loads(value)
    except ValueError:
        return name, value


def _int_at_least(low: int):
    """argparse type: an integer >= ``low``, with the bound named in the error."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected an integer >= {low}, got {text!r}"
            ) from None
        if v < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {v}")
        return v

    return parse


def _logger_argument(parser: argparse.ArgumentParser) -> None:
    from .experiments.loggers import LOGGERS

    parser.add_argument(
        "--logger",
        nargs="?",
        const="csv",
        default=None,
        choices=LOGGERS,
        help="log each run with a torchrl logger under OUT/logs/ (csv when given without a "
        "value; tensorboard, wandb and mlflow need their extras)",
    )


_positive_int = _int_at_least(1)
_nonnegative_int = _int_at_least(0)


def _train(args: argparse.Namespace) -> int:
    from .experiments import RunConfig, run

    dyna = args.algo.startswith("dyna")
    deep = args.algo.startswith("torchrl")
    if args.updates is not None and not dyna:
        raise SystemExit(
            f"dynamlac train: --updates applies to dyna-sac/dyna-mlac, not {args.algo}"
        )
    config = RunConfig(
        args.algo,
        args.setting,
        args.episodes,
        tuple(range(args.seed0, args.seed0 + args.seeds)),
        args.updates if dyna else None,
        dict(args.set or ()),
        stop_when_converged=args.stop_when_converged,
        reference_mode=args.reference_mode,
        dtype=args.dtype,
        param_set=args.params.replace("-", "_"),
        env=args.env,
    )
    bar = None
    if not args.quiet:
        from tqdm import tqdm

        # torchrl's baselines train their learners one after another: count learner-episodes.
        total = args.episodes * (args.seeds if deep else 1)
        unit = "learner-ep" if deep else "ep"
        bar = tqdm(total=total, desc=f"{config.algorithm} episodes", unit=unit)
    last = [0]

    def on_episode(e: int) -> None:
        if bar is not None:
            bar.update(e - last[0])
        last[0] = e

    summary = run(
        config, args.out, on_episode=on_episode, logger=args.logger, logger_name=config.algorithm
    )
    if bar is not None:
        bar.close()
    st = summary["stats"]
    print(
        json.dumps(
            {
                "out": args.out,
                "episodes": summary["episodes_done"],
                "wall_time_s": round(summary["wall_time_s"], 1),
                "first_above": st["first_above"],
                "k_in_a_row": st["k_in_a_row"],
            },
            indent=2,
        )
    )
    return 0


def _reference_algorithms(names: list[str] | None) -> bool | tuple[str, ...]:
    """--reference-mode [ALGO ...]: absent → False, bare → True, else the algorithms named."""
    if names is None:
        return False
    return True if not names else tuple(n.replace("-", "_") for n in names)


def _sweep(args: argparse.Namespace) -> int:
    from .experiments import run_sweep

    preset = "full" if args.full else "quick"
    seeds = args.seeds if args.seeds is not None else (4 if preset == "quick" else 32)
    from .experiments.sweep import SweepError

    try:
        res = run_sweep(
            args.figure,
            args.out,
            preset=preset,
            seeds=seeds,
            seed0=args.seed0,
            jobs=args.jobs,
            progress=not args.quiet,
            logger=args.logger,
            backend=args.backend,
            address=args.address,
            retries=args.retries,
            shard_seeds=args.shard_seeds,
            shard_index=args.shard_index,
            max_episodes=args.max_episodes,
            reference_mode=_reference_algorithms(args.reference_mode),
            overrides=dict(args.set or ()),
            only=args.only,
        )
    except SweepError as err:
        print(f"dynamlac sweep: error: {err}", file=sys.stderr)
        return 1
    print(
        f"{res['cells']}/{res['expected']} cells finished in {res['wall_time_s']:.0f} s; "
        f"wrote {args.out}/rise_times.csv, {args.out}/report.md"
        + "".join(f", {f}" for f in res["figures"])
    )
    with open(f"{args.out}/report.md") as f:
        print(f.read())
    return 0


def _plot(args: argparse.Namespace) -> int:
    from .experiments import aggregate

    res = aggregate(args.dir)
    print("\n".join(res["figures"]) or "no finished cells")
    return 0


def _report(args: argparse.Namespace) -> int:
    from .experiments import aggregate

    aggregate(args.dir)
    with open(f"{args.dir}/report.md") as f:
        print(f.read())
    return 0


def _status(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from .experiments.status import status_table, sweep_status

    for i, d in enumerate(args.dirs):
        rows = sweep_status(d)
        if args.json:
            items = [asdict(r) | {"total": r.total, "eta_s": r.eta_s} for r in rows]
            print(json.dumps({"dir": d, "runs": items}))
        else:
            print(("\n" if i else "") + f"## {d}\n\n{status_table(rows)}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    import os

    from .experiments.comparison import write_comparison

    runs = {}
    for item in args.runs:
        label, sep, path = item.rpartition("=")  # labels may hold "=" (P=8)
        if not sep:
            label, path = os.path.basename(os.path.normpath(item)), item
        if label in runs:
            raise ValueError(f"two runs are labelled {label!r}; label them LABEL=DIR")
        runs[label] = path
    md, png = write_comparison(runs, args.out, partial=args.partial)
    with open(md) as f:
        print(f.read())
    print("\n".join(p for p in (md, png) if p))
    return 0


def _show(args: argparse.Namespace) -> int:
    from .experiments.show import show

    for path in show(args.dir, learner_index=args.learner):
        print(path)
    return 0


def _demo(args: argparse.Namespace) -> int:
    from .envs import PendulumSwingUpEnv

    env = PendulumSwingUpEnv(args.num_envs, args.u_max)
    volts = torch.linspace(-args.u_max, args.u_max, args.num_envs, dtype=torch.float64)[:, None]
    td = env.rollout(env.max_steps, policy=lambda td: td.set("action", volts.clone()))
    returns = td["next", "reward"].sum(dim=(1, 2))
    print(f"{'constant voltage [V]':>22} | {'return over 100 steps':>22}")
    for u, r in zip(volts[:, 0].tolist(), returns.tolist(), strict=True):
        print(f"{u:22.2f} | {r:22.1f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dynamlac",
        description="Dyna-MLAC: LLR actor-critic learners (SAC, MLAC, Dyna-SAC, Dyna-MLAC) on "
        "the DC-motor pendulum swing-up, many seeds as one batch.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    tr = sub.add_parser(
        "train",
        help="train B learners of one algorithm; resumable",
        description="Train one algorithm for S seeds as one batch. Writes "
        "DIR/curves.csv, DIR/summary.json and DIR/checkpoint.pt; "
        "rerunning the same command on DIR resumes.",
    )
    tr.add_argument(
        "--algo",
        required=True,
        choices=ALGOS,
        help="sac (standard actor-critic), mlac, dyna-sac or dyna-mlac; or torchrl's own deep "
        "baselines torchrl-soft-ac (soft actor-critic, not the paper's SAC) and torchrl-td3 "
        "(docs/comparison.rst)",
    )
    tr.add_argument(
        "--setting",
        default="hard",
        choices=("hard", "normal"),
        help="hard: ±1.5 V, threshold −1700 (Fig. 2a); normal: ±3 V, −1000 (Fig. 2b)",
    )
    tr.add_argument(
        "--updates",
        type=_positive_int,
        default=None,
        help="planning updates per control step P (Dyna only; default 64)",
    )
    tr.add_argument("--seeds", type=_positive_int, default=8, help="number of learners (seeds)")
    tr.add_argument(
        "--seed0", type=_nonnegative_int, default=0, help="first seed; learner i gets seed0 + i"
    )
    tr.add_argument("--episodes", type=_positive_int, default=100, help="learning episodes")
    tr.add_argument("--out", required=True, help="output directory")
    tr.add_argument(
        "--stop-when-converged",
        action="store_true",
        help="stop once every learner met both rise-time rules",
    )
    from .envs.presets import ENV_PRESETS

    tr.add_argument(
        "--env",
        default="pendulum_swingup",
        choices=("pendulum_swingup", *ENV_PRESETS),
        help="the paper's DC-motor pendulum (default; --setting picks its bound) or an env "
        "preset: gym:Pendulum-v1 (Gymnasium, threshold −400, docs/other_env.rst)",
    )
    tr.add_argument(
        "--reference-mode",
        action="store_true",
        help="replay every artefact of the authors' code at once (docs/implementation.rst)",
    )
    tr.add_argument(
        "--params",
        default="table1",
        choices=("table1", "fig2b-files"),
        help="parameter set: table1 (the paper's Table I, default) or fig2b-files (the rates "
        "the authors' ±3 V result files were made with: SAC 0.005/0.1, MLAC 0.02/0.1, Dyna "
        "0.03/0.1 with simulated rates halved, model k 9)",
    )
    tr.add_argument(
        "--dtype",
        default=None,
        choices=("float64", "float32"),
        help="float dtype of the env and of every memory (default float64; torchrl's baselines "
        "are float32 only)",
    )
    tr.add_argument(
        "--set",
        action="append",
        type=_override,
        metavar="NAME=VALUE",
        help="override one parameter (repeatable): a LearnerParams field for the LLR learners "
        "(e.g. critic_memory=250), a DeepRLParams field for torchrl's baselines (e.g. "
        "gamma=0.97, updates_per_step=4, warmup_frames=1000)",
    )
    _logger_argument(tr)
    tr.add_argument("--quiet", action="store_true", help="no progress bar")
    tr.set_defaults(func=_train)

    sw = sub.add_parser(
        "sweep",
        help="run every cell of a paper figure (or of the torchrl baselines)",
        description="Run the cells of Fig. 2a (hard), Fig. 2b (normal), Fig. 3 "
        "(memory sizes) or the torchrl baselines (soft actor-critic and TD3, both settings; "
        "docs/comparison.rst), one process per cell in a pool of "
        "J workers; finished cells are skipped.",
    )
    from .experiments.grids import FIGURES

    sw.add_argument("figure", choices=tuple(FIGURES))
    g = sw.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="few cells, short budgets (default)")
    g.add_argument("--full", action="store_true", help="the paper's grid and budgets")
    sw.add_argument(
        "--seeds",
        type=_positive_int,
        default=None,
        help="learners per cell (default 4 quick, 32 full)",
    )
    sw.add_argument("--seed0", type=_nonnegative_int, default=0, help="first seed")
    sw.add_argument("--jobs", type=_positive_int, default=2, help="worker processes")
    sw.add_argument("--out", required=True, help="output directory")
    from .experiments.backends import BACKENDS

    sw.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local process pool (default) or Ray (needs the [ray] extra)",
    )
    sw.add_argument(
        "--address",
        default=None,
        help="Ray cluster to join: auto or HOST:PORT (default RAY_ADDRESS, else a local Ray "
        "with --jobs CPUs)",
    )
    sw.add_argument(
        "--retries",
        type=_nonnegative_int,
        default=3,
        help="Ray: runs of a cell whose worker died (default 3)",
    )
    sw.add_argument(
        "--shard-seeds",
        type=_positive_int,
        default=None,
        metavar="N",
        help="split each cell's seeds into shards of N learners (separate tasks, merged)",
    )
    sw.add_argument(
        "--shard-index",
        type=_nonnegative_int,
        nargs="+",
        default=None,
        metavar="I",
        help="with --shard-seeds: run only shards I ... (0-based, in seed order) of each "
        "selected cell, e.g. $SLURM_ARRAY_TASK_ID; the last to finish merges the cell",
    )
    sw.add_argument(
        "--max-episodes",
        type=_positive_int,
        default=None,
        metavar="E",
        help="cap every cell's episode budget at E (a smoke test of a grid or a cluster)",
    )
    sw.add_argument(
        "--only",
        nargs="+",
        default=None,
        metavar="PATTERN",
        help="run only the cells whose names match (shell patterns, e.g. 'dyna_sac_*_P512'); "
        "several processes with different --only can share one --out",
    )
    sw.add_argument(
        "--reference-mode",
        nargs="*",
        default=None,
        metavar="ALGO",
        help="run the cells with the authors' code's artefacts (docs/implementation.rst): "
        "every cell, or with ALGO names only those algorithms' (e.g. dyna-sac dyna-mlac)",
    )
    sw.add_argument(
        "--set",
        action="append",
        type=_override,
        metavar="NAME=VALUE",
        help="override one parameter in every cell (repeatable), e.g. smoothing_solver=triangular",
    )
    _logger_argument(sw)
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_sweep)

    for name, func, text in (
        ("plot", _plot, "rebuild the figures of a sweep directory"),
        ("report", _report, "rebuild and print report.md of a sweep"),
    ):
        p = sub.add_parser(name, help=text, description=text)
        p.add_argument("dir", help="sweep output directory")
        p.set_defaults(func=func)

    st = sub.add_parser(
        "status",
        help="how far sweeps or runs have got (finished, in progress, not started)",
        description="For each sweep (or train) directory: one row per cell — finished, in "
        "progress or not started, learner-episodes done, wall time, cost per learner-episode "
        "and the core time left at that cost — with the shards of unfinished cells; read "
        "from the result files and checkpoints, nothing is run.",
    )
    st.add_argument("dirs", nargs="+", metavar="DIR", help="sweep or train output directories")
    st.add_argument("--json", action="store_true", help="one JSON object per directory")
    st.set_defaults(func=_status)

    cmp_ = sub.add_parser(
        "compare",
        help="head-to-head table and figure of finished runs (docs/comparison.rst)",
        description="Write OUT/comparison.md, OUT/comparison.rst (the same table for Sphinx) "
        "and OUT/comparison.png for finished run "
        "directories (sweep cells or train outputs) of one setting: rise times under both "
        "rules, env steps to the threshold, last-10 greedy return, wall time per "
        "learner-episode and per learner to the threshold.",
    )
    cmp_.add_argument("runs", nargs="+", metavar="[LABEL=]DIR", help="finished run directories")
    cmp_.add_argument("--out", required=True, help="output directory")
    cmp_.add_argument(
        "--partial",
        action="store_true",
        help="a sharded sweep cell not finished yet enters with its finished shards so far, "
        "labelled '(B of N learners)'",
    )
    cmp_.set_defaults(func=_compare)

    sh = sub.add_parser(
        "show",
        help="heat maps of V and π with the greedy trajectory, and a GIF",
        description="For a `dynamlac train` directory: value_policy.png and "
        "swingup.gif of one learner.",
    )
    sh.add_argument("dir", help="train output directory")
    sh.add_argument("--learner", type=_nonnegative_int, default=0, help="which learner")
    sh.set_defaults(func=_show)

    demo = sub.add_parser("demo", help="roll out the batched pendulum under constant voltages")
    demo.add_argument("--num-envs", type=_positive_int, default=5, help="pendulums in the batch")
    demo.add_argument("--u-max", type=float, default=3.0, help="voltage bound in V (> 0)")
    demo.set_defaults(func=_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    set_reproducible_numerics()
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError, ImportError) as err:
        print(f"dynamlac {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
