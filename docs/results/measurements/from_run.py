"""Store finished 32-seed run directories (``dynamlac train`` / sweep cells) as measurement files:

    python docs/results/measurements/from_run.py runs/fig2a-full/cells/dyna_sac_hard_P1 ...

Each file keeps what the table and the Fig. 2a sweep directory are rebuilt from: the config,
the per-learner learning curves and the wall time (``table.py``, ``to_sweep.py``).
"""

import json
import os
import sys

from dynamlac_torch.experiments.runner import atomic_write_text, load_summary, read_curves

HERE = os.path.dirname(os.path.abspath(__file__))


def main(dirs: list[str]) -> None:
    for d in dirs:
        summary = load_summary(d)
        if summary is None:
            raise SystemExit(f"{d}: not a finished run (no finished summary.json)")
        cfg = summary["config"]
        curves = read_curves(d)
        P = cfg["planning_steps"]
        algo = cfg["algorithm"]
        name = f"{algo}_{cfg['setting']}" + (f"_P{P}" if P is not None else "")
        name += f"_{len(cfg['seeds'])}seeds_{cfg['episodes']}ep"
        flag = f" --updates {P}" if P is not None else ""
        record = {
            "algorithm": algo,
            "setting": cfg["setting"],
            "planning_steps": P,
            "seeds": cfg["seeds"],
            "wall_time_s": summary["wall_time_s"],
            "curves": curves.tolist(),
            "command": f"dynamlac train --algo {algo.replace('_', '-')} --setting "
            f"{cfg['setting']}{flag} --seeds {len(cfg['seeds'])} --episodes {cfg['episodes']} "
            "--out DIR",
        }
        atomic_write_text(os.path.join(HERE, name + ".json"), json.dumps(record) + "\n")
        print(name)


if __name__ == "__main__":
    main(sys.argv[1:])
