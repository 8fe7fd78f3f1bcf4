"""Every example script runs (small budgets)."""

import importlib.util
import os

import pytest
import torch

EXAMPLES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples")


def load(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(EXAMPLES, f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_own_pipeline_example():
    curves = load("own_pipeline").main(["--learners", "2", "--episodes", "2", "--updates", "2"])
    assert curves.shape == (2, 2) and bool(torch.isfinite(curves).all())


def test_gym_pendulum_example_learns():
    """MLAC on Pendulum-v1 at a small budget: the greedy return (mean over the 10 fixed starts)
    of the last two episodes beats the first two by far more than a frozen policy could (its
    curve would be flat: the starts are the same every episode)."""
    pytest.importorskip("gymnasium")
    curves = load("gym_pendulum").main(["--algo", "mlac", "--learners", "2", "--episodes", "8"])
    assert curves.shape == (2, 8) and bool((curves <= 0).all())
    first, last = curves[:, :2].mean().item(), curves[:, -2:].mean().item()
    assert last > first + 150, (first, last)


def test_examples_are_all_tested():
    scripts = {f[:-3] for f in os.listdir(EXAMPLES) if f.endswith(".py")}
    assert scripts == {"own_pipeline", "gym_pendulum"}
