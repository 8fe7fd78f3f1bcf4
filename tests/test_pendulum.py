"""PendulumSwingUpEnv: specs, physics vs an independent integrator, flags, resets, bad input."""

import math

import numpy as np
import pytest
import torch
from scipy.integrate import solve_ivp
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from dynamlac_torch.envs import PendulumSwingUpEnv, rk4_step, swingup_reward, wrap_angle
from dynamlac_torch.envs.pendulum import PendulumConstants

C = PendulumConstants()


def scipy_step(state, u, c=C, dt=0.03):
    """Independent high-accuracy integration of the same ODE over one control period."""

    def f(_t, x):
        th, om = x
        return [
            om,
            (c.m * c.g * c.l * math.sin(th) - (c.b + c.K**2 / c.R) * om + c.K / c.R * u) / c.J,
        ]

    sol = solve_ivp(f, (0.0, dt), state, method="DOP853", rtol=1e-12, atol=1e-12)
    return sol.y[:, -1]


def wrap_np(th):
    return (th + math.pi) % (2 * math.pi) - math.pi


@pytest.mark.parametrize("num_envs", [1, 4, 7])
def test_check_env_specs(num_envs):
    check_env_specs(PendulumSwingUpEnv(num_envs))


def test_float32_specs():
    env = PendulumSwingUpEnv(4, dtype=torch.float32)
    check_env_specs(env)
    assert env.reset()["observation"].dtype == torch.float32


def test_random_rollout_shapes_and_angle_range():
    torch.manual_seed(0)
    env = PendulumSwingUpEnv(5, 3.0)
    td = env.rollout(250, break_when_any_done=False)
    assert td.batch_size == torch.Size([5, 250])
    th = td["next", "observation"][..., 0]
    assert bool((th >= -math.pi).all()) and bool((th < math.pi).all())
    assert td["action"].abs().max() <= 3.0


def test_one_step_against_scipy_random_states():
    """100 random states and actions: one control step vs DOP853 (rtol=atol=1e-12)."""
    rng = np.random.default_rng(0)
    states = np.stack([rng.uniform(-math.pi, math.pi, 100), rng.uniform(-30, 30, 100)], -1)
    us = rng.uniform(-3, 3, 100)
    ours = rk4_step(torch.tensor(states), torch.tensor(us)[:, None], C, 0.03, 10).numpy()
    ref = np.stack([scipy_step(s, u) for s, u in zip(states, us, strict=False)])
    assert np.abs(ours - ref).max() < 1e-6


@pytest.mark.parametrize("u_max", [3.0, 1.5])
def test_e1_action_sequences_against_scipy(u_max):
    """SPEC E1: sequences of 100 uniform actions from the start state, env vs DOP853."""
    rng = np.random.default_rng(1)
    n_seq = 20
    env = PendulumSwingUpEnv(n_seq, u_max)
    td = env.reset()
    actions = rng.uniform(-u_max, u_max, (100, n_seq))
    ref = np.tile([math.pi, 0.0], (n_seq, 1))
    max_dth = max_dom = 0.0
    for t in range(100):
        td["action"] = torch.tensor(actions[t])[:, None]
        td = env.step(td)
        obs = td["next", "observation"].numpy()
        ref = np.stack([scipy_step(ref[i], actions[t, i]) for i in range(n_seq)])
        dth = np.abs(wrap_np(obs[:, 0] - ref[:, 0])).max()
        max_dth = max(max_dth, dth)
        max_dom = max(max_dom, np.abs(obs[:, 1] - ref[:, 1]).max())
        td = td["next"].clone()
    assert max_dth <= 1e-6
    assert max_dom <= 1e-5


@pytest.mark.parametrize("start", [(math.pi - 0.5, 0.0), (0.3, 5.0)])
def test_e2_energy_conserved_without_friction(start):
    env = PendulumSwingUpEnv(1, b=0.0, K=0.0, start_state=start)
    c = env.constants

    def energy(s):
        return 0.5 * c.J * s[1] ** 2 + c.m * c.g * c.l * math.cos(s[0])

    td = env.reset()
    e0 = energy(td["observation"][0].tolist())
    for _ in range(100):
        td["action"] = torch.zeros(1, 1, dtype=torch.float64)
        td = env.step(td)["next"].clone()
        assert abs(energy(td["observation"][0].tolist()) - e0) <= 1e-6 * c.m * c.g * c.l


def test_e2_energy_never_increases_with_friction():
    env = PendulumSwingUpEnv(1, start_state=(0.3, 5.0))
    c = env.constants
    td = env.reset()
    prev = None
    for _ in range(100):
        td["action"] = torch.zeros(1, 1, dtype=torch.float64)
        td = env.step(td)["next"].clone()
        th, om = td["observation"][0].tolist()
        e = 0.5 * c.J * om**2 + c.m * c.g * c.l * math.cos(th)
        if prev is not None:
            assert e <= prev + 1e-12
        prev = e


def test_e3_start_state_zero_action():
    env = PendulumSwingUpEnv(1)
    td = env.reset()
    assert torch.allclose(td["observation"], torch.tensor([[-math.pi, 0.0]], dtype=torch.float64))
    total = 0.0
    for t in range(100):
        td["action"] = torch.zeros(1, 1, dtype=torch.float64)
        out = env.step(td)
        r = out["next", "reward"].item()
        if t == 0:
            assert (
                out["next", "observation"]
                .sub(torch.tensor([[-math.pi, 0.0]], dtype=torch.float64))
                .abs()
                .max()
                <= 1e-12
            )
            assert abs(r - (-5 * math.pi**2)) <= 1e-9
        total += r
        td = out["next"].clone()
    assert abs(total - (-500 * math.pi**2)) <= 1e-6


def test_reward_formula_on_next_state():
    s = torch.tensor([[0.5, -2.0], [-3.0, 10.0]], dtype=torch.float64)
    u = torch.tensor([[1.0], [-2.5]], dtype=torch.float64)
    r = swingup_reward(s, u)
    expected = torch.tensor(
        [[-5 * 0.25 - 0.1 * 4 - 1.0], [-5 * 9 - 0.1 * 100 - 6.25]], dtype=torch.float64
    )
    assert torch.allclose(r, expected, atol=0, rtol=1e-15)
    # The env's reward is this function of the *next* observation and the clamped action.
    env = PendulumSwingUpEnv(2, 1.5)
    td = env.reset()
    td["action"] = torch.tensor([[0.7], [-4.0]], dtype=torch.float64)
    out = env.step(td)
    want = swingup_reward(out["next", "observation"], td["action"].clamp(-1.5, 1.5))
    assert torch.equal(out["next", "reward"], want)


def test_e4_clamp_to_u_max():
    for u_max in (3.0, 1.5):
        env = PendulumSwingUpEnv(2, u_max)
        td = env.reset()
        td["action"] = torch.tensor([[5.0], [u_max]], dtype=torch.float64)
        out = env.step(td)["next"]
        assert torch.equal(out["observation"][0], out["observation"][1])
        assert torch.equal(out["reward"][0], out["reward"][1])
        td = env.reset()
        td["action"] = torch.tensor([[-7.0], [-u_max]], dtype=torch.float64)
        out = env.step(td)["next"]
        assert torch.equal(out["observation"][0], out["observation"][1])


def test_e5_truncation_at_step_100():
    env = PendulumSwingUpEnv(3)
    td = env.reset()
    for t in range(1, 101):
        td["action"] = torch.full((3, 1), 0.3, dtype=torch.float64)
        out = env.step(td)
        done, trunc, term = (out["next", k] for k in ("done", "truncated", "terminated"))
        assert not bool(term.any())
        if t < 100:
            assert not bool(done.any()) and not bool(trunc.any())
        else:
            assert bool(done.all()) and bool(trunc.all())
        td = out["next"].clone()


def test_e6_equal_rows():
    env = PendulumSwingUpEnv(4)
    td = env.rollout(30, policy=lambda td: td.set("action", torch.ones(4, 1, dtype=torch.float64)))
    obs = td["next", "observation"]
    assert all(torch.equal(obs[0], obs[i]) for i in range(4))


def test_partial_reset_only_masked():
    env = PendulumSwingUpEnv(4)
    td = env.reset()
    for _ in range(5):
        td["action"] = torch.ones(4, 1, dtype=torch.float64)
        td = env.step(td)["next"].clone()
    before = td["observation"].clone()
    mask = torch.tensor([[True], [False], [True], [False]])
    td["_reset"] = mask
    out = env.reset(td)
    start = torch.tensor([-math.pi, 0.0], dtype=torch.float64)
    assert torch.equal(out["observation"][0], start) and torch.equal(out["observation"][2], start)
    assert torch.equal(out["observation"][1], before[1])
    assert torch.equal(env.state[1], before[1]) and torch.equal(env.state[3], before[3])
    # The step counter restarts only for the reset rows: they truncate 5 steps later.
    td = out
    for _t in range(95):
        td["action"] = torch.zeros(4, 1, dtype=torch.float64)
        o = env.step(td)
        td = o["next"].clone()
    assert o["next", "truncated"].squeeze(-1).tolist() == [False, True, False, True]


def test_wrap_angle_range():
    th = torch.tensor([-math.pi, math.pi, 3 * math.pi, -7.0, 0.0, 100.0], dtype=torch.float64)
    w = wrap_angle(th)
    assert bool((w >= -math.pi).all()) and bool((w < math.pi).all())
    assert w[1].item() == -math.pi


def test_presets():
    assert PendulumSwingUpEnv.hard(2).u_max == 1.5
    assert PendulumSwingUpEnv.normal(2).u_max == 3.0
    assert PendulumSwingUpEnv.hard(2).action_spec.space.high.max().item() == 1.5


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_nonfinite_action_raises(bad):
    env = PendulumSwingUpEnv(2)
    td = env.reset()
    td["action"] = torch.tensor([[0.0], [bad]], dtype=torch.float64)
    with pytest.raises(ValueError, match="action"):
        env.step(td)


def test_wrong_action_shape_and_dtype():
    env = PendulumSwingUpEnv(2)
    td = env.reset()
    with pytest.raises(ValueError, match="action"):
        env._step(TensorDict({"action": torch.zeros(2, 2, dtype=torch.float64)}, [2]))
    td["action"] = torch.zeros(2, 1, dtype=torch.float32)
    with pytest.raises(TypeError, match="action"):
        env.step(td)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"J": 0.0}, "J"),
        ({"m": -1.0}, "m"),
        ({"l": 0.0}, "l"),
        ({"R": -2.0}, "R"),
        ({"dt": 0.0}, "dt"),
        ({"u_max": -1.0}, "u_max"),
        ({"max_steps": 0}, "max_steps"),
        ({"substeps": 0}, "substeps"),
        ({"num_envs": 0}, "num_envs"),
        ({"b": -1.0}, "b"),
        ({"J": float("nan")}, "J"),
    ],
)
def test_bad_constructor_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        PendulumSwingUpEnv(**kwargs)


def test_unknown_constant_rejected():
    with pytest.raises(TypeError, match="plant constant"):
        PendulumSwingUpEnv(1, mass=3.0)
