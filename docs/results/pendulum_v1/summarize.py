"""Table and figure of the Pendulum-v1 cells (issue 18):
``python docs/results/pendulum_v1/summarize.py [DIR]``.

DIR (default: this file's folder) holds one ``dynamlac train --env gym:Pendulum-v1`` output
folder per algorithm (``sac``, ``mlac``, ``dyna_sac``, ``dyna_mlac``); writes ``table.rst`` and
``learning_curves.png`` there.
"""

import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dynamlac_torch.experiments.files import atomic_path
from dynamlac_torch.experiments.report import rst_table
from dynamlac_torch.experiments.runner import atomic_write_text, read_curves  # noqa: E402

ALGOS = ("sac", "mlac", "dyna_sac", "dyna_mlac")
LABEL = {"sac": "SAC", "mlac": "MLAC", "dyna_sac": "Dyna-SAC", "dyna_mlac": "Dyna-MLAC"}


def main(root: str) -> None:
    rows, fig = [], plt.figure(figsize=(6.4, 4.2))
    for algo in ALGOS:
        d = os.path.join(root, algo)
        if not os.path.exists(os.path.join(d, "summary.json")):
            continue
        with open(os.path.join(d, "summary.json")) as f:
            s = json.load(f)
        c = read_curves(d)
        P = s["config"].get("planning_steps")
        name = LABEL[algo] + (f" (P = {P})" if P else "")
        st = s["stats"]
        fa, kr = st["first_above"], st["k_in_a_row"]

        def fmt(x):
            if x["mean"] is None:
                return f"never ({x['n_converged']}/{x['n_runs']})"
            ci = "" if x["ci_low"] is None else f" [{x['ci_low']:.1f}, {x['ci_high']:.1f}]"
            return f"{x['mean']:.1f}{ci} ({x['n_converged']}/{x['n_runs']})"

        last10 = c[:, -10:].mean(1)
        rows.append(
            (
                name,
                str(c.shape[1]),
                fmt(fa),
                fmt(kr),
                f"{last10.mean():.0f}",
                f"{int((last10 >= -400).sum())}/{c.shape[0]}",
                f"{s['wall_time_s'] / 60:.0f}",
            )
        )
        mean = c.mean(0)
        plt.plot(range(1, c.shape[1] + 1), mean.tolist(), label=name)
        plt.fill_between(
            range(1, c.shape[1] + 1), c.min(0).values.tolist(), c.max(0).values.tolist(), alpha=0.15
        )
    plt.axhline(-400, color="k", lw=0.8, ls=":")
    plt.xlabel("learning episode")
    plt.ylabel("greedy return (mean over 10 fixed starts)")
    plt.title("Pendulum-v1, 8 learners: mean (line) and range (band)")
    plt.grid(alpha=0.3)
    plt.legend(fontsize=8)
    with atomic_path(os.path.join(root, "learning_curves.png"), ".png") as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")
    head = (
        "algorithm",
        "episodes",
        "rise time, first ≥ −400",
        "rise time, 3 in a row",
        "mean of last 10",
        "last 10 ≥ −400",
        "minutes",
    )
    text = rst_table(head, rows)
    atomic_write_text(os.path.join(root, "table.rst"), text)
    print(text)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__)))
