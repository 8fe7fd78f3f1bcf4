"""The paper's sweep grids, episode budgets and published numbers (spec §13.5, §13.6, §14)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = [
    "FIGURES",
    "JAVA_AGENT_HARD",
    "PAPER_FIG2",
    "PAPER_FIG3",
    "THRESHOLDS",
    "Cell",
    "figure_cells",
]

#: Rise-time threshold on the greedy return per setting (spec §13.4): hard ±1.5 V, normal ±3 V.
THRESHOLDS = {"hard": -1700.0, "normal": -1000.0}

P_GRID = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512)
#: learning-episode budgets per P (spec §13.5)
BUDGETS = {
    ("hard", "dyna_sac"): dict(
        zip(P_GRID, (300, 300, 250, 200, 150, 100, 50, 50, 40, 30), strict=True)
    ),
    ("hard", "dyna_mlac"): dict(
        zip(P_GRID, (300, 300, 250, 200, 150, 100, 50, 50, 40, 30), strict=True)
    ),
    ("normal", "dyna_sac"): dict(
        zip(P_GRID, (300, 300, 300, 300, 300, 300, 300, 50, 50, 20), strict=True)
    ),
    ("normal", "dyna_mlac"): dict(
        zip(P_GRID, (300, 300, 300, 300, 300, 300, 50, 50, 50, 20), strict=True)
    ),
}
NON_DYNA_EPISODES = 600

#: Fig. 3: memory sizes and the k used with each, per component (spec §14.3)
FIG3_SIZES = (15, 30, 60, 125, 250, 500, 1000, 2000)
FIG3_K = {
    "actor": (2, 2, 2, 2, 3, 5, 10, 20),
    "critic": (2, 2, 2, 3, 5, 10, 20, 40),
    "model": (2, 3, 5, 10, 10, 20, 20, 40),
}

# The authors' Java agent (amoliu/rl at HEAD, rebuilt outside this repository) run on this
# package's plant with its drivers' settings, hard setting: (algorithm, P) -> (converged, runs)
# within the paper's episode budget (issue 21's measurement; docs/reproduction.rst).
JAVA_AGENT_HARD = {("dyna_sac", 128): (19, 32), ("dyna_sac", 512): (11, 16)}

# Published rise times (first_above): (converged, runs, mean, ci_low, ci_high); P = 1 is the
# plotted 2^0 point, i.e. the SAC / MLAC value (spec §14.1, §14.2).
PAPER_FIG2 = {
    "hard": {
        "dyna_sac": {
            1: (32, 32, 130.6, 112.7, 148.5),
            2: (32, 32, 103.8, 86.4, 121.2),
            4: (32, 32, 89.8, 71.7, 107.9),
            8: (27, 32, 53.6, 43.2, 63.9),
            16: (28, 32, 37.6, 25.0, 50.2),
            32: (25, 32, 34.2, 22.6, 45.8),
            64: (23, 32, 15.0, 11.5, 18.5),
            128: (27, 32, 14.7, 10.7, 18.6),
            256: (26, 32, 9.7, 6.9, 12.5),
            512: (25, 32, 13.0, 9.5, 16.6),
        },
        "dyna_mlac": {
            1: (31, 32, 95.9, 78.7, 113.0),
            2: (31, 32, 59.7, 52.0, 67.5),
            4: (32, 32, 53.6, 44.5, 62.8),
            8: (32, 32, 35.0, 23.2, 46.8),
            16: (31, 32, 30.5, 19.2, 41.7),
            32: (27, 32, 17.8, 13.6, 22.0),
            64: (28, 32, 10.6, 8.3, 13.0),
            128: (27, 32, 8.6, 6.1, 11.0),
            256: (25, 32, 11.4, 8.1, 14.7),
            512: (17, 32, 8.2, 5.7, 10.8),
        },
    },
    "normal": {
        "dyna_sac": {
            1: (24, 40, 142.9, 102.5, 183.3),
            2: (40, 40, 82.5, 64.6, 100.5),
            4: (37, 40, 52.2, 40.7, 63.7),
            8: (36, 40, 45.8, 38.3, 53.2),
            16: (36, 40, 31.2, 23.2, 39.3),
            32: (34, 40, 14.0, 11.5, 16.6),
            64: (39, 40, 31.3, 8.4, 54.1),
            128: (34, 40, 5.2, 4.3, 6.2),
            256: (34, 40, 4.4, 2.4, 6.5),
            512: (34, 40, 2.7, 2.1, 3.4),
        },
        "dyna_mlac": {
            1: (32, 40, 137.5, 103.2, 171.8),
            2: (31, 40, 98.0, 75.1, 120.9),
            4: (35, 40, 72.5, 59.7, 85.4),
            8: (36, 40, 52.5, 39.8, 65.2),
            16: (36, 40, 32.4, 23.8, 41.1),
            32: (37, 40, 16.5, 13.6, 19.4),
            64: (30, 40, 9.1, 7.6, 10.6),
            128: (30, 40, 7.0, 4.5, 9.6),
            256: (36, 40, 4.4, 3.3, 5.5),
            512: (36, 40, 3.1, 2.1, 4.1),
        },
    },
}
#: The plotted 2^0 points are the non-Dyna algorithms.
PAPER_NON_DYNA = {"dyna_sac": "sac", "dyna_mlac": "mlac"}

#: Fig. 3, episode-20 greedy return: (mean, 95% CI half-width) per component and N.
PAPER_FIG3 = {
    "actor": dict(
        zip(
            FIG3_SIZES,
            (
                (-4702, 978),
                (-4135, 169),
                (-3723, 214),
                (-3040, 353),
                (-2474, 522),
                (-1181, 469),
                (-793, 36),
                (-1198, 382),
            ),
            strict=True,
        )
    ),
    "critic": dict(
        zip(
            FIG3_SIZES,
            (
                (-4615, 188),
                (-4650, 142),
                (-4786, 129),
                (-4439, 176),
                (-1573, 604),
                (-1174, 340),
                (-1041, 333),
                (-1077, 298),
            ),
            strict=True,
        )
    ),
    "model": dict(
        zip(
            FIG3_SIZES,
            (
                (-4076, 572),
                (-3096, 537),
                (-1629, 521),
                (-1380, 535),
                (-1088, 345),
                (-985, 344),
                (-850, 90),
                (-1017, 345),
            ),
            strict=True,
        )
    ),
}


@dataclass(frozen=True)
class Cell:
    """One point of a sweep: an algorithm, a setting, P, an episode budget, optional overrides.

    ``max_seeds`` caps the cell's learners below the sweep's seed count (the baselines' normal
    setting runs 16 of the sweep's 32); None runs them all. ``tag`` ends the cell's name, to tell
    apart cells that differ only in their overrides (a sensitivity check). ``param_set`` names a
    parameter set of :data:`~dynamlac_torch.params.PARAM_SETS` (None: Table I).
    ``reference_mode`` runs the cell with every replayable artefact of the authors' code
    (:func:`~dynamlac_torch.params.reference_preset`)."""

    figure: str
    algorithm: str
    setting: str
    episodes: int
    planning_steps: int | None = None
    overrides: tuple[tuple[str, Any], ...] = field(default_factory=tuple)
    component: str | None = None
    memory: int | None = None
    max_seeds: int | None = None
    tag: str | None = None
    param_set: str | None = None
    reference_mode: bool = False

    def to_dict(self) -> dict:
        d = asdict(self)
        d["overrides"] = [list(o) for o in self.overrides]
        for name in ("max_seeds", "tag", "param_set"):
            if d[name] is None:
                del d[name]  # the sweep.json of every earlier sweep still matches
        if not d["reference_mode"]:
            del d["reference_mode"]
        return d

    def seeds(self, sweep_seeds: list[int]) -> list[int]:
        """This cell's seeds out of the sweep's."""
        return list(sweep_seeds if self.max_seeds is None else sweep_seeds[: self.max_seeds])

    @classmethod
    def from_dict(cls, d: dict) -> Cell:
        d = dict(d)
        d["overrides"] = tuple(tuple(o) for o in d["overrides"])
        return cls(**d)

    @property
    def name(self) -> str:
        parts = [self.algorithm, self.setting]
        if self.planning_steps is not None:
            parts.append(f"P{self.planning_steps}")
        if self.component is not None:
            parts.append(f"{self.component}{self.memory}")
        if self.tag is not None:
            parts.append(self.tag)
        return "_".join(parts)


def figure_cells(figure: str, preset: str = "quick") -> list[Cell]:
    """The cells of ``fig2a``, ``fig2b``, ``fig3`` or ``baselines`` for the ``quick`` or
    ``full`` preset."""
    if figure not in FIGURES:
        raise ValueError(f"figure must be one of {sorted(FIGURES)}, got {figure!r}")
    if preset not in ("quick", "full"):
        raise ValueError(f"preset must be 'quick' or 'full', got {preset!r}")
    return FIGURES[figure](preset)


#: The parameter set each figure's cells run with: Fig. 2b like the authors' ±3 V files
#: (spec §14.4), the others Table I.
FIGURE_PARAM_SETS = {"fig2b": "fig2b_files"}


def _fig2(setting: str, figure: str, preset: str) -> list[Cell]:
    ps = FIGURE_PARAM_SETS.get(figure)
    if preset == "full":
        cells = [Cell(figure, a, setting, NON_DYNA_EPISODES, param_set=ps) for a in ("sac", "mlac")]
        if ps is not None:  # and the two rules with Table I's rates beside them
            cells += [
                Cell(figure, a, setting, NON_DYNA_EPISODES, tag="table1") for a in ("sac", "mlac")
            ]
        for algo in ("dyna_sac", "dyna_mlac"):
            for P in P_GRID:
                budget = BUDGETS[(setting, algo)][P]
                cells.append(Cell(figure, algo, setting, budget, P, param_set=ps))
        return cells
    # Quick: the shape of the trade-off in minutes — the two rules without planning and the
    # Dyna variants at 4 and 16 planning updates per step, with short budgets.
    cells = [Cell(figure, a, setting, 40, param_set=ps) for a in ("sac", "mlac")]
    for algo in ("dyna_sac", "dyna_mlac"):
        cells += [
            Cell(figure, algo, setting, 40, 4, param_set=ps),
            Cell(figure, algo, setting, 30, 16, param_set=ps),
        ]
    return cells


def _fig3(preset: str) -> list[Cell]:
    sizes = FIG3_SIZES if preset == "full" else (60, 500)
    cells = []
    for comp, ks in FIG3_K.items():
        for N, k in zip(FIG3_SIZES, ks, strict=True):
            if N in sizes:
                over = ((f"{comp}_memory", N), (f"{comp}_k", k))
                cells.append(
                    Cell(
                        "fig3",
                        "dyna_mlac",
                        "normal",
                        20 if preset == "full" else 10,
                        64 if preset == "full" else 16,
                        over,
                        comp,
                        N,
                    )
                )
    return cells


def shard_first_seed(name: str) -> int:
    """The first seed of a shard directory ``seeds_a-b`` (shards sort by it: their names sort
    as text, seeds as numbers)."""
    return int(name.removeprefix("seeds_").split("-")[0])


#: torchrl's deep baselines (issue 17, docs/comparison.rst): learning episodes per cell and
#: the normal setting's learner count (the hard setting runs the sweep's 32).
BASELINE_ALGORITHMS = ("torchrl_soft_ac", "torchrl_td3")
BASELINE_EPISODES = 300
BASELINE_NORMAL_SEEDS = 16
#: The hyper-parameters the full cells run with (DeepRLParams overrides): torchrl's published
#: settings unless the sensitivity check (docs/comparison.rst) picked others. TD3's pick was
#: decided with 7 of its 8 cells finished (the last could no longer reach its 8/8) and is final;
#: soft-AC's was decided with 6 of its 8 finished (neither of the other two could still reach
#: the winner's 6/8).
BASELINE_OVERRIDES: dict[str, tuple[tuple[str, Any], ...]] = {
    "torchrl_soft_ac": (("gamma", 0.97), ("updates_per_step", 4), ("warmup_frames", 1000)),
    "torchrl_td3": (("gamma", 0.99), ("updates_per_step", 4), ("warmup_frames", 1000)),
}


def _baselines(preset: str) -> list[Cell]:
    if preset == "quick":
        return [
            Cell("baselines", a, "hard", 20, None, BASELINE_OVERRIDES[a])
            for a in BASELINE_ALGORITHMS
        ]
    cells = []
    for setting, max_seeds in (("hard", None), ("normal", BASELINE_NORMAL_SEEDS)):
        for a in BASELINE_ALGORITHMS:
            cells.append(
                Cell(
                    "baselines",
                    a,
                    setting,
                    BASELINE_EPISODES,
                    None,
                    BASELINE_OVERRIDES[a],
                    max_seeds=max_seeds,
                )
            )
    return cells


FIGURES = {
    "fig2a": lambda preset: _fig2("hard", "fig2a", preset),
    "fig2b": lambda preset: _fig2("normal", "fig2b", preset),
    "fig3": _fig3,
    "baselines": _baselines,
}
