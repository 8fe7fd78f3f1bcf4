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


def test_gym_pendulum_example():
    pytest.importorskip("gymnasium")
    curves = load("gym_pendulum").main(["--learners", "2", "--episodes", "2", "--updates", "2"])
    assert curves.shape == (2, 2) and bool((curves <= 0).all())


def test_examples_are_all_tested():
    scripts = {f[:-3] for f in os.listdir(EXAMPLES) if f.endswith(".py")}
    assert scripts == {"own_pipeline", "gym_pendulum"}
