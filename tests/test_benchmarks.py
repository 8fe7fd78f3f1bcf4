"""The prepared GPU script, as a small dry run on the CPU (where every difference must be 0)."""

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
