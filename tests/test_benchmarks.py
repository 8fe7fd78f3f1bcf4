"""The benchmark scripts: the prepared GPU script as a small CPU dry run (every difference
must be 0), and the helpers the other scripts are built from."""

import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_cuda_check_dry_run_on_cpu_agrees_exactly(tmp_path):
    out = tmp_path / "cuda_check.md"
    args = ["--device", "cpu", "--batches", "4", "8", "--base", "4", "--check", "4"]
    script = os.path.join(ROOT, "benchmarks", "cuda_check.py")
    subprocess.run([sys.executable, script, *args, "--out", str(out)], check=True, cwd=ROOT)
    text = out.read_text()
    checks = [line for line in text.splitlines() if line.startswith(("| LLR", "| planning"))]
    assert len(checks) == 4
    for line in checks:
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[2] == "True", line
        assert all(c in ("–", "0.0e+00") for c in cells[3:]), line
    throughput = [line for line in text.splitlines() if line.startswith("| float")]
    assert len(throughput) == 5  # 2 dtypes × 2 batch sizes + the CPU reference


def _bench_module(name):
    import importlib

    sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.pop(0)


def test_sweep_cell_grid_estimate_sums_the_full_grid():
    from dynamlac_torch.experiments.grids import figure_cells

    sweep_cell = _bench_module("sweep_cell")
    cells = figure_cells("fig2a", "full")
    # 1 s per learner-episode everywhere: the grid is Σ episodes × 32 seeds on 2 cores.
    flat = {("sac", None): 1.0, ("mlac", None): 1.0}
    flat.update({(a, p): 1.0 for a in ("dyna_sac", "dyna_mlac") for p in (4, 32)})
    expected = sum(c.episodes for c in cells) * 32 / 2 / 3600
    assert abs(sweep_cell.grid_estimate_h(flat) - expected) < 1e-12
    # Cost P seconds at P (a line through (4, 4) and (32, 32)): Dyna cells cost E × P each.
    linear = {("sac", None): 0.0, ("mlac", None): 0.0}
    linear.update({(a, p): float(p) for a in ("dyna_sac", "dyna_mlac") for p in (4, 32)})
    expected = sum(c.episodes * c.planning_steps for c in cells if c.planning_steps) * 32 / 7200
    assert abs(sweep_cell.grid_estimate_h(linear) - expected) < 1e-9


def test_sweep_cell_rejects_bad_plan():
    script = os.path.join(ROOT, "benchmarks", "sweep_cell.py")
    res = subprocess.run(
        [sys.executable, script, "--plan", "8", "4"], cwd=ROOT, capture_output=True, text=True
    )
    assert res.returncode != 0 and "--plan" in res.stderr


def test_profiles_split_search_fits_and_the_rest():
    import torch

    profiles = _bench_module("profiles")
    q, X = torch.rand(4, 1, 2, dtype=torch.float64), torch.rand(4, 50, 2, dtype=torch.float64)
    A, b = torch.rand(4, 8, 3, dtype=torch.float64), torch.rand(4, 8, 1, dtype=torch.float64)

    def update():
        torch.cdist(q, X, compute_mode="donot_use_mm_for_euclid_dist").topk(5, largest=False)
        torch.linalg.lstsq(A, b, driver="gels")
        (q + 1.0).sum()

    lines = profiles.op_profile(update, updates=3, top=4)
    assert lines[0].endswith("dispatched aten ops per update: 5")  # cdist, topk, lstsq, add, sum
    parts = {row.split("|")[1].strip(): row for row in lines if row.startswith("| ")}
    for part in ("neighbour search (cdist + topk)", "fits (lstsq, solve)", "everything else"):
        assert float(parts[part].split("|")[2]) > 0, part


def test_compile_benchmark_reports_exactness():
    import torch

    compile_bench = _bench_module("compile")
    a = [torch.tensor([1.0, 2.0], dtype=torch.float64)]
    assert compile_bench.compare(a, [a[0].clone()]) == (True, 0.0)
    same, diff = compile_bench.compare(a, [a[0] + torch.tensor([0.0, 2.0**-51])])
    assert not same and diff == 2.0**-51
    # The eager backend only traces (no code generation): its pieces must agree bit for bit.
    script = os.path.join(ROOT, "benchmarks", "compile.py")
    args = ["--backend", "eager", "--batch", "2", "--updates", "2", "--rows", "rk4", "dyna_sac"]
    res = subprocess.run(
        [sys.executable, script, *args], cwd=ROOT, capture_output=True, text=True, check=True
    )
    rows = [line for line in res.stdout.splitlines() if line.startswith("| ") and "µs" in line]
    assert len(rows) == 2
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[4] == "True" and float(cells[5]) == 0.0, row
    bad = subprocess.run(
        [sys.executable, script, "--rows", "nope"], cwd=ROOT, capture_output=True, text=True
    )
    assert bad.returncode != 0 and "--rows" in bad.stderr
    bad = subprocess.run(
        [sys.executable, script, "--backend", "nope"], cwd=ROOT, capture_output=True, text=True
    )
    assert bad.returncode != 0 and "--backend" in bad.stderr


def test_head_to_head_times_every_requested_algorithm(tmp_path):
    out = tmp_path / "h2h.md"
    script = os.path.join(ROOT, "benchmarks", "head_to_head.py")
    args = ["--episodes", "1", "--batch", "2", "--only", "sac", "torchrl_td3", "--out", str(out)]
    subprocess.run([sys.executable, script, *args], check=True, cwd=ROOT, capture_output=True)
    rows = [line for line in out.read_text().splitlines() if line.startswith("| ")][1:]
    assert [r.split("|")[1].strip() for r in rows] == ["SAC (LLR)", "torchrl TD3"]
    cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows]
    assert cells[0][1] == "2" and cells[1][1] == "1"
    assert float(cells[0][3]) > 0 and cells[1][4] == "1"


def test_reference_mode_benchmark_times_every_mode(tmp_path):
    out = tmp_path / "reference_mode.md"
    script = os.path.join(ROOT, "benchmarks", "reference_mode.py")
    subprocess.run(
        [sys.executable, script, "--batch", "2", "--repeat", "1", "--out", str(out)],
        check=True,
        cwd=ROOT,
    )
    rows = [
        line for line in out.read_text().splitlines() if line.startswith(("| planning", "| insert"))
    ]
    assert len(rows) == 3  # two algorithms and the insertion, at B = 2
    for line in rows:
        cells = [c.strip() for c in line.strip("|").split("|")]
        ratio = float(cells[-1].rstrip("x"))
        assert ratio > 0 and cells[1] == "2", line
