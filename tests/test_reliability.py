"""Killed runs and sweeps: SIGKILL mid-run, rerun, compare with an uninterrupted run."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
import torch

from dynamlac_torch.experiments import read_curves

TRAIN = [
    "-m",
    "dynamlac_torch.cli",
    "train",
    "--algo",
    "dyna-mlac",
    "--setting",
    "hard",
    "--updates",
    "2",
    "--seeds",
    "2",
    "--episodes",
    "4",
    "--quiet",
]


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    return env


def _wait_for(path, proc, timeout=300.0):
    t0 = time.time()
    while not os.path.exists(path):
        if proc.poll() is not None:
            pytest.fail(f"process ended (rc={proc.returncode}) before {path} appeared")
        if time.time() - t0 > timeout:
            proc.kill()
            pytest.fail(f"timeout waiting for {path}")
        time.sleep(0.05)


def _checkpoint_episode(path):
    try:
        return int(torch.load(path, weights_only=False)["episodes_done"])
    except Exception:
        return 0


@pytest.mark.slow
def test_train_sigkill_resume_is_bitwise(tmp_path):
    ref, cut = str(tmp_path / "ref"), str(tmp_path / "cut")
    subprocess.run(
        [sys.executable, *TRAIN, "--out", ref], check=True, env=_env(), capture_output=True
    )
    proc = subprocess.Popen(
        [sys.executable, *TRAIN, "--out", cut],
        env=_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ckpt = os.path.join(cut, "checkpoint.pt")
    _wait_for(ckpt, proc)
    t0 = time.time()
    while _checkpoint_episode(ckpt) < 2 and proc.poll() is None and time.time() - t0 < 300:
        time.sleep(0.05)
    time.sleep(0.7)  # somewhere inside episode 3
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not os.path.exists(os.path.join(cut, "summary.json"))
    subprocess.run(
        [sys.executable, *TRAIN, "--out", cut], check=True, env=_env(), capture_output=True
    )
    assert torch.equal(read_curves(cut), read_curves(ref))
    with open(os.path.join(cut, "curves.csv")) as a, open(os.path.join(ref, "curves.csv")) as b:
        assert a.read() == b.read()


SWEEP = textwrap.dedent("""
    import sys
    from dynamlac_torch.experiments import Cell, run_sweep
    cells = [Cell("fig2a", "sac", "hard", 2), Cell("fig2a", "mlac", "hard", 2),
             Cell("fig2a", "dyna_sac", "hard", 2, 2)]
    run_sweep("fig2a", sys.argv[1], seeds=2, jobs=1, progress=False, cells=cells)
""")


@pytest.mark.slow
def test_sweep_sigkill_loses_and_redoes_nothing(tmp_path):
    out = str(tmp_path / "sw")
    proc = subprocess.Popen(
        [sys.executable, "-c", SWEEP, out],
        env=_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    first = os.path.join(out, "cells", "sac_hard", "summary.json")
    _wait_for(first, proc)
    time.sleep(1.0)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    stamp = os.path.getmtime(first)
    with open(first) as f:
        before = f.read()
    subprocess.run([sys.executable, "-c", SWEEP, out], check=True, env=_env(), capture_output=True)
    assert os.path.getmtime(first) == stamp  # the finished cell was not redone
    with open(first) as f:
        assert f.read() == before
    for cell in ("sac_hard", "mlac_hard", "dyna_sac_hard_P2"):
        assert os.path.exists(os.path.join(out, "cells", cell, "summary.json")), cell
    assert os.path.exists(os.path.join(out, "report.md"))
