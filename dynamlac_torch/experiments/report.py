"""``report.md``: our rise times / end performance next to the paper's (spec §14)."""

from __future__ import annotations

import itertools
import math
import os
import statistics

from .grids import PAPER_FIG2, PAPER_FIG3, PAPER_NON_DYNA, THRESHOLDS
from .runner import atomic_write_text, read_curves
from .stats import CellStats, fisher_exact_p

__all__ = [
    "cell_mode",
    "end_performance",
    "fig2_consistency",
    "fig2b_claims",
    "fig3_claims",
    "fig3_points",
    "figure_stats",
    "paper_fig2",
    "pool_counts",
    "rst_table",
    "write_report",
]


def rst_table(header, rows) -> str:
    """A reStructuredText simple table of ``header`` and ``rows`` (sequences of strings)."""
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    line = "  ".join("=" * w for w in widths)
    body = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    head = "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)).rstrip()
    return "\n".join([line, head, line, *body, line]) + "\n"


def paper_fig2(setting: str, algorithm: str, planning_steps: int | None):
    """Published (conv, runs, mean, low, high) for a cell, or None (genuine P = 1 Dyna runs)."""
    table = PAPER_FIG2[setting]
    if planning_steps is None:
        dyna = {v: k for k, v in PAPER_NON_DYNA.items()}[algorithm]
        return table[dyna][1]
    if planning_steps == 1:
        return None  # the paper's 2^0 point is the non-Dyna algorithm
    return table[algorithm].get(planning_steps)


def end_performance(curves) -> tuple[float, float | None, int]:
    """Mean of the last-episode greedy return, 95% CI half-width (1.96·sd/√n), n."""
    last = [float(x) for x in curves[:, -1]]
    n = len(last)
    mean = statistics.fmean(last)
    half = 1.96 * statistics.stdev(last) / math.sqrt(n) if n > 1 else None
    return mean, half, n


#: the columns of fig3_returns.csv, one row per point (:func:`fig3_points`)
FIG3_POINT_FIELDS = (
    "component",
    "memory",
    "k",
    "mode",
    "episode",
    "mean",
    "half_width",
    "runs",
    "paper_mean",
    "paper_half_width",
    "overlap",
)


def fig3_points(out: str, done: list) -> list[dict]:
    """One dict per finished Fig. 3 cell of ``done`` [(Cell, summary)]: component, memory N,
    k, mode, the last episode's greedy return over the learners (mean, 95% CI half-width,
    runs, episode), the paper's point (spec §14.3) and whether the two CIs overlap (bool; a
    single run's point is its value)."""
    points = []
    for cell, summary in done:
        curves = read_curves(os.path.join(out, "cells", cell.name))
        mean, half, n = end_performance(curves)
        pm, ph = PAPER_FIG3[cell.component][cell.memory]
        points.append(
            {
                "component": cell.component,
                "memory": cell.memory,
                "k": dict(cell.overrides)[f"{cell.component}_k"],
                "mode": cell_mode(summary),
                "episode": curves.shape[1],
                "mean": mean,
                "half_width": half,
                "runs": n,
                "paper_mean": pm,
                "paper_half_width": ph,
                "overlap": _overlaps(
                    {"mean": mean, "half_width": half}, {"mean": pm, "half_width": ph}
                ),
            }
        )
    return points


def _interval(pt: dict) -> tuple[float, float]:
    half = pt["half_width"] or 0.0
    return pt["mean"] - half, pt["mean"] + half


def _rises(points: list[dict]) -> list[float]:
    """Differences of the means of consecutive points."""
    return [b["mean"] - a["mean"] for a, b in itertools.pairwise(points)]


def _overlaps(a: dict, b: dict) -> bool:
    (alo, ahi), (blo, bhi) = _interval(a), _interval(b)
    return alo <= bhi and blo <= ahi


def fig3_claims(points: list[dict]) -> list[tuple[str, bool | None, str]]:
    """The paper's four Fig. 3 claims (spec §14.4) checked on :func:`fig3_points`' points, by
    the rules of docs/results/fig3/PLAN.md: (claim, holds — None while a point it needs is
    missing —, the numbers it rests on)."""
    series = {}
    for pt in points:
        series.setdefault(pt["component"], {})[pt["memory"]] = pt

    def get(comp, *sizes):
        have = series.get(comp, {})
        return None if any(n not in have for n in sizes) else [have[n] for n in sizes]

    def fmt(pt):
        return f"{pt['mean']:.0f} ± {pt['half_width'] or 0:.0f}"

    claims = []
    flat = {c: get(c, 1000, 2000) for c in ("actor", "critic", "model")}
    if any(v is None for v in flat.values()):
        claims.append(("flat from about 1000 samples", None, "N = 1000 and 2000 not all run"))
    else:
        ok = {c: _overlaps(a, b) for c, (a, b) in flat.items()}
        detail = "; ".join(
            f"{c} {fmt(a)} vs {fmt(b)} ({'overlap' if ok[c] else 'apart'})"
            for c, (a, b) in flat.items()
        )
        claims.append(("flat from about 1000 samples", all(ok.values()), detail))
    model = get("model", 15, 30, 125, 250, 500, 1000, 2000)
    if model is None:
        claims.append(
            ("the process model collapses below about 60 samples", None, "model points missing")
        )
    else:
        small, large, ref = model[:2], model[2:6], model[6]
        ok = all(p["mean"] < -2500 and not _overlaps(p, ref) for p in small) and all(
            _overlaps(p, ref) for p in large
        )
        detail = ", ".join(f"N = {p['memory']}: {fmt(p)}" for p in model)
        claims.append(("the process model collapses below about 60 samples", ok, detail))
    critic = get("critic", *(15, 30, 60, 125, 250, 500, 1000, 2000))
    if critic is None:
        claims.append(("the critic jumps between 125 and 250", None, "critic points missing"))
    else:
        rises = _rises(critic)
        jump = rises[3]  # 125 → 250
        ok = not _overlaps(critic[3], critic[4]) and jump == max(rises)
        claims.append(
            (
                "the critic jumps between 125 and 250",
                ok,
                f"125: {fmt(critic[3])}, 250: {fmt(critic[4])}; rise {jump:.0f}, "
                f"largest consecutive rise {max(rises):.0f}",
            )
        )
    actor = get("actor", 15, 30, 60, 125, 250, 500, 1000)
    if actor is None:
        claims.append(("the actor improves smoothly", None, "actor points missing"))
    else:
        rises = _rises(actor)
        total = actor[-1]["mean"] - actor[0]["mean"]
        ok = total > 0 and max(rises) < 0.5 * total
        claims.append(
            (
                "the actor improves smoothly",
                ok,
                f"15 → 1000 rises {total:.0f}, the largest step {max(rises):.0f}"
                + (f" ({max(rises) / total:.0%})" if total > 0 else ""),
            )
        )
    return claims


def cell_mode(summary: dict) -> str:
    """``reference`` for a run in the authors' code's mode, else ``default``; a parameter set
    other than Table I follows in brackets (``default (fig2b_files)``)."""
    config = summary["config"]
    mode = "reference" if config.get("reference_mode") else "default"
    param_set = config.get("param_set", "table1")
    return mode if param_set == "table1" else f"{mode} ({param_set})"


def _cell_name(d: dict) -> str:
    from .grids import Cell

    return Cell.from_dict(d).name


def _overlap(lo, hi, plo, phi) -> str:
    if lo is None or plo is None:
        return "–"
    return "yes" if lo <= phi and plo <= hi else "**no**"


#: per-cell and pooled Fisher p below which a converged count is inconsistent with the
#: paper's (issue 21's criterion: a Bonferroni-like per-cell level, a plain pooled one)
CELL_P_MIN, POOLED_P_MIN = 0.0025, 0.05
#: the pooled rows cover the many-planning-updates regime
POOLED_P_FROM = 64


def pool_counts(pooled: dict, key, planning_steps: int | None, counts: tuple) -> None:
    """Add one cell's (converged, runs, paper converged, paper runs) to ``pooled[key]`` (the
    four sums and the list of P) if it is in the pooled regime, P ≥ :data:`POOLED_P_FROM`."""
    if planning_steps is None or planning_steps < POOLED_P_FROM:
        return
    acc = pooled.setdefault(key, [0, 0, 0, 0, []])
    for i, v in enumerate(counts):
        acc[i] += v
    acc[4].append(planning_steps)


def fig2_consistency(done: list) -> list[str]:
    """Markdown lines checking a Fig. 2 sweep's cells against the paper's: converged counts per
    cell (two-sided Fisher p ≥ :data:`CELL_P_MIN`), pooled over P ≥ :data:`POOLED_P_FROM` per
    Dyna algorithm and mode (p ≥ :data:`POOLED_P_MIN`), and overlapping first_above CIs."""
    rows, pooled = [], {}
    for cell, s in done:
        p = paper_fig2(cell.setting, cell.algorithm, cell.planning_steps)
        if p is None:
            continue
        fa = CellStats(**s["stats"]["first_above"])
        pc = fisher_exact_p(fa.n_converged, fa.n_runs, p[0], p[1])
        overlap = _overlap(fa.ci_low, fa.ci_high, p[3], p[4])
        rows.append((cell.name, cell_mode(s), pc, overlap))
        key = (cell.algorithm, cell_mode(s))
        pool_counts(pooled, key, cell.planning_steps, (fa.n_converged, fa.n_runs, p[0], p[1]))
    if not rows:
        return []
    low = [f"{n} ({m}, p = {pc:.2g})" for n, m, pc, _ in rows if pc < CELL_P_MIN]
    apart = [f"{n} ({m})" for n, m, _, ov in rows if ov == "**no**"]
    lines = [
        "Consistency with the paper's counts and means (two-sided Fisher exact tests; "
        f"per cell p ≥ {CELL_P_MIN}, pooled over P ≥ {POOLED_P_FROM} p ≥ {POOLED_P_MIN}):",
        "",
        f"* cells with p < {CELL_P_MIN}: {', '.join(low) if low else 'none'} "
        f"(of {len(rows)} with a published count)",
        f"* cells whose first_above CI misses the paper's: {', '.join(apart) if apart else 'none'}",
    ]
    for (algo, mode), (c, n, pc, pn, ps) in sorted(pooled.items()):
        pv = fisher_exact_p(c, n, pc, pn)
        verdict = "consistent" if pv >= POOLED_P_MIN else "**inconsistent**"
        lines.append(
            f"* pooled {algo}, {mode}, P ∈ {{{', '.join(map(str, sorted(ps)))}}}: "
            f"{c}/{n} against the paper's {pc}/{pn}, p = {pv:.2g} ({verdict})"
        )
    return lines


def _rise_interval(st: CellStats) -> tuple[float, float] | None:
    """A cell's first_above CI, a single converged run's rise time as a point, None if no run
    converged."""
    if st.mean is None:
        return None
    return (st.mean, st.mean) if st.ci_low is None else (st.ci_low, st.ci_high)


def _pair(a: tuple[str, CellStats], b: tuple[str, CellStats]) -> tuple[bool, str]:
    """Whether two cells' rise-time CIs overlap (False when either never converged), and the
    numbers: both cells and the Fisher p of their converged counts."""
    (na, sa), (nb, sb) = a, b
    ia, ib = _rise_interval(sa), _rise_interval(sb)
    ok = ia is not None and ib is not None and ia[0] <= ib[1] and ib[0] <= ia[1]
    if ok:
        word = "overlap"
    elif ia is None or ib is None:
        word = "apart: one never converged"
    else:
        word = f"apart: {na if sa.mean > sb.mean else nb} slower"
    p = fisher_exact_p(sa.n_converged, sa.n_runs, sb.n_converged, sb.n_runs)
    return ok, f"{na} {sa.format()} vs {nb} {sb.format()} ({word}; counts p = {p:.2g})"


def figure_stats(done: list) -> dict[tuple[str, int | None], CellStats]:
    """first_above statistics of the figure's own cells among ``done`` [(Cell, summary)], keyed
    by (algorithm, P; None for SAC and MLAC). Tagged cells — arms run beside the grid, such as
    Fig. 2b's SAC and MLAC with Table I's rates (tag ``table1``) — are left out: they share
    their (algorithm, P) with a figure cell, and the figure compares like with like."""
    return {
        (cell.algorithm, cell.planning_steps): CellStats(**s["stats"]["first_above"])
        for cell, s in done
        if cell.tag is None
    }


def fig2b_claims(done: list) -> list[tuple[str, bool | None, str]]:
    """The paper's two Fig. 2b claims (spec §14.4) checked on the finished cells ``done``
    [(Cell, summary)] by the rules of docs/results/fig2b/PLAN.md — SAC ≈ MLAC: their
    first_above CIs overlap; Dyna-SAC ≈ Dyna-MLAC: their CIs overlap at every P ≥ 2. The
    converged counts' Fisher p is given beside, not part of the rule. Only the cells with the
    figure's own rates (untagged) count. Returns (claim, holds — None while a cell it needs is
    missing —, the numbers it rests on)."""
    stats = figure_stats(done)
    claims = []
    if ("sac", None) in stats and ("mlac", None) in stats:
        ok, detail = _pair(("SAC", stats["sac", None]), ("MLAC", stats["mlac", None]))
        claims.append(("SAC ≈ MLAC", ok, detail))
    else:
        claims.append(("SAC ≈ MLAC", None, "SAC and MLAC not both run"))
    from .grids import P_GRID

    grid = [P for P in P_GRID if P >= 2]
    have = [P for P in grid if ("dyna_sac", P) in stats and ("dyna_mlac", P) in stats]
    pairs = {
        P: _pair(("Dyna-SAC", stats["dyna_sac", P]), ("Dyna-MLAC", stats["dyna_mlac", P]))
        for P in have
    }
    failing = [P for P in have if not pairs[P][0]]
    detail = "; ".join(f"P = {P}: {pairs[P][1]}" for P in have) or "no P with both cells run"
    if failing:
        holds = False  # one P apart already fails the claim, whatever the missing ones show
        detail = f"apart at P = {', '.join(map(str, failing))} — {detail}"
    elif len(have) < len(grid):
        holds = None
        missing = [P for P in grid if P not in have]
        detail = f"P = {', '.join(map(str, missing))} not both run yet — {detail}"
    else:
        holds = True
    claims.append(("Dyna-SAC ≈ Dyna-MLAC", holds, detail))
    return claims


def _claim_lines(plan: str, claims: list[tuple[str, bool | None, str]]) -> list[str]:
    lines = ["", f"The paper's claims ({plan}, fixed before running):", ""]
    for claim, holds, detail in claims:
        verdict = "not checkable yet" if holds is None else ("holds" if holds else "**fails**")
        lines.append(f"* {claim}: {verdict} — {detail}")
    return lines


def write_report(out: str, meta: dict, done: list, figures: list[str]) -> str:
    fig, preset, seeds = meta["figure"], meta["preset"], meta["seeds"]
    lines = [f"# {fig} — {preset} preset, {len(seeds)} seeds ({seeds[0]}…{seeds[-1]})", ""]
    wall = sum(s["wall_time_s"] for _, s in done)
    lines.append(f"{len(done)} finished cells; summed cell wall time {wall / 60:.1f} min.")
    finished = {c.name for c, _ in done}
    missing = [_cell_name(c) for c in meta.get("cells", [])]
    missing = [n for n in missing if n not in finished]
    if missing:
        lines.append(f"Not run (yet): {', '.join(missing)}.")
    lines.append("")
    if fig == "baselines":
        from .comparison import comparison_row, comparison_table

        for setting in ("hard", "normal"):
            rows = [
                comparison_row(cell.name, s, read_curves(os.path.join(out, "cells", cell.name)))
                for cell, s in done
                if cell.setting == setting
            ]
            if rows:
                lines += [
                    f"## {setting} setting (threshold {THRESHOLDS[setting]})",
                    "",
                    "torchrl's deep baselines (docs/comparison.rst): rise time in learning "
                    "episodes, mean [95% CI] (converged/runs); env steps = rise episode × 100.",
                    "",
                    comparison_table(rows),
                ]
    elif fig == "fig3":
        lines += [
            "Episode-20 greedy return (mean ± 95% CI half-width) of Dyna-MLAC, ±3 V, "
            "varying one memory at a time (its k scaled with it); every point is also in "
            "`fig3_returns.csv`.",
            "",
            "| component | N | k | mode | ours | paper | CIs overlap |",
            "|---|---|---|---|---|---|---|",
        ]
        points = fig3_points(out, done)
        for pt in points:
            ours = (
                f"{pt['mean']:.0f} ± {pt['half_width']:.0f} (n={pt['runs']}, episode "
                f"{pt['episode']})"
                if pt["half_width"] is not None
                else f"{pt['mean']:.0f}"
            )
            lines.append(
                f"| {pt['component']} | {pt['memory']} | {pt['k']} | {pt['mode']} | {ours} | "
                f"{pt['paper_mean']} ± {pt['paper_half_width']} | "
                f"{'yes' if pt['overlap'] else '**no**'} |"
            )
        lines += _claim_lines("docs/results/fig3/PLAN.md", fig3_claims(points))
    else:
        thr = done[0][1]["threshold"] if done else None
        lines += [
            f"Rise time in learning episodes (threshold {thr}); mean [95% CI] (converged/runs). "
            "`first_above` is the published figures' rule; the paper's numbers are "
            "`first_above` (32 runs hard, 40 normal). The P = 1 paper entry of Dyna is the "
            "SAC/MLAC value; our genuine P = 1 Dyna runs have no published counterpart. "
            "Fisher p: two-sided Fisher exact test of our converged count against the paper's. "
            "Mode: `default` (exact search, the package spec) or `reference` (the authors' code, "
            "`reference_mode=True`).",
            "",
            "| algorithm | P | episodes | mode | ours first_above | paper | CIs overlap | "
            "converged ours / paper | Fisher p | "
            "ours k_in_a_row (3) | ours first ≥ thr−100 | wall [s] |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for cell, s in done:
            st = {r: CellStats(**s["stats"][r]) for r in s["stats"]}
            fa = st["first_above"]
            p = paper_fig2(cell.setting, cell.algorithm, cell.planning_steps)
            ptxt = "–" if p is None else f"{p[2]:.1f} [{p[3]:.1f}, {p[4]:.1f}] ({p[0]}/{p[1]})"
            ov = "–" if p is None else _overlap(fa.ci_low, fa.ci_high, p[3], p[4])
            P = "–" if cell.planning_steps is None else cell.planning_steps
            conv = f"{fa.n_converged}/{fa.n_runs}"
            fisher = "–"
            if p is not None:
                conv += f" / {p[0]}/{p[1]}"
                fisher = f"{fisher_exact_p(fa.n_converged, fa.n_runs, p[0], p[1]):.2g}"
            lines.append(
                f"| {cell.algorithm} | {P} | {cell.episodes} | {cell_mode(s)} | {fa.format()} | "
                f"{ptxt} | {ov} | {conv} | {fisher} | "
                f"{st['k_in_a_row'].format()} | {st['first_above_relaxed'].format()} | "
                f"{s['wall_time_s']:.0f} |"
            )
        check = fig2_consistency(done)
        if check and preset != "full":
            check[0] = check[0].removesuffix(":") + (
                f" — a {preset} sweep's budgets are shorter than the paper's, so its counts "
                "cannot match them:"
            )
        lines += ["", *check]
        if fig == "fig2b" and done:
            lines += _claim_lines("docs/results/fig2b/PLAN.md", fig2b_claims(done))
    from .status import status_table, sweep_status

    lines += [
        "",
        "## Progress",
        "",
        "Every cell of the grid: finished, in progress (from its checkpoint or its shards') or "
        "not started, with its cost so far (`dynamlac status` adds when an unfinished run last "
        "wrote).",
        "",
        # Quiet: an unreadable file shows as such in the table (the sweep warns where it runs).
        status_table(sweep_status(out, warn=False), last_written=False),
    ]
    if figures:
        lines += ["", *[f"![{os.path.basename(f)}]({os.path.basename(f)})" for f in figures]]
    text = "\n".join(lines) + "\n"
    atomic_write_text(os.path.join(out, "report.md"), text)
    return text
