"""Turn the measurement files (per-learner learning curves of 32-seed runs) into the table of
docs/reproduction.rst:

    python docs/results/measurements/table.py > docs/results/fig2a_partial.rst
"""

import glob
import json
import os

from dynamlac_torch.experiments import cell_stats, first_above, k_in_a_row
from dynamlac_torch.experiments.report import paper_fig2, rst_table
from dynamlac_torch.experiments.stats import fisher_exact_p

HERE = os.path.dirname(os.path.abspath(__file__))
rows = []
for path in sorted(glob.glob(os.path.join(HERE, "*.json"))):
    name = os.path.basename(path)[:-5]
    with open(path) as f:
        d = json.load(f)
    algo, setting = d["algorithm"], d["setting"]
    P = d.get("planning_steps")
    curves = d["curves"]
    thr = -1700.0 if setting == "hard" else -1000.0
    fa = cell_stats([first_above(c, thr) for c in curves])
    kr = cell_stats([k_in_a_row(c, thr, 3) for c in curves])
    rel = cell_stats([first_above(c, thr - 100) for c in curves])
    p = paper_fig2(setting, algo, P)
    ptxt = "–" if p is None else f"{p[2]:.1f} [{p[3]:.1f}, {p[4]:.1f}] ({p[0]}/{p[1]})"
    ov = "–"
    if p is not None and fa.ci_low is not None:
        ov = "yes" if fa.ci_low <= p[4] and p[3] <= fa.ci_high else "no"
    fisher = "–" if p is None else f"{fisher_exact_p(fa.n_converged, fa.n_runs, p[0], p[1]):.2g}"
    rows.append(
        (
            algo,
            "–" if P is None else str(P),
            str(len(curves[0])),
            d.get("mode", "default"),
            fa.format(),
            ptxt,
            ov,
            fisher,
            kr.format(),
            rel.format(),
            f"{d['wall_time_s'] / 60:.1f}",
        )
    )
header = (
    "algorithm",
    "P",
    "episodes",
    "mode",
    "ours first_above",
    "paper",
    "CIs overlap",
    "Fisher p",
    "ours 3 in a row",
    "ours first ≥ −1800",
    "wall [min]",
)
# Grid order: SAC, MLAC, then each Dyna algorithm by increasing P.
ORDER = {"sac": 0, "mlac": 1, "dyna_sac": 2, "dyna_mlac": 3}
rows.sort(key=lambda r: (ORDER[r[0]], 0 if r[1] == "–" else int(r[1])))
print(rst_table(header, rows), end="")
