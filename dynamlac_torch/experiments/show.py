"""``dynamlac show``: value function and policy heat maps with the greedy trajectory, and a GIF."""

from __future__ import annotations

import json
import math
import os

import torch

from ..learner import ActorCriticLearner
from ..trainers import SETTINGS
from ..trainers.evaluation import greedy_returns
from .runner import RunConfig

__all__ = ["load_learner", "show"]


def load_learner(run_dir: str) -> tuple[ActorCriticLearner, RunConfig]:
    """Rebuild the learners of a run directory from its config and latest checkpoint."""
    with open(os.path.join(run_dir, "config.json")) as f:
        config = RunConfig.from_dict(json.load(f))
    path = os.path.join(run_dir, "checkpoint.pt")
    if not os.path.exists(path):
        raise FileNotFoundError(f"{run_dir!r} has no checkpoint.pt; run `dynamlac train` first")
    state = torch.load(path, weights_only=False)
    preset = config.preset()
    u_max = SETTINGS[config.setting]["u_max"]
    learner = ActorCriticLearner(
        len(config.seeds),
        preset.rule,
        preset.learner,
        list(config.seeds),
        u_max=u_max,
        use_model=preset.uses_model,
    )
    learner.load_state_dict(state["learner"])
    return learner, config


@torch.no_grad()
def greedy_trajectory(learner: ActorCriticLearner, u_max: float) -> torch.Tensor:
    """Greedy episode of every learner: states [B, 101, 2] (start included)."""
    from ..envs import PendulumSwingUpEnv

    env = PendulumSwingUpEnv(learner.num_learners, u_max)
    td = env.rollout(100, policy=learner.greedy_module(), break_when_any_done=False)
    return torch.cat([td["observation"][:, :1], td["next", "observation"]], dim=1)


def show(
    run_dir: str, *, learner_index: int = 0, out_dir: str | None = None, resolution: int = 81
) -> list[str]:
    """Write ``value_policy.png`` and ``swingup.gif`` for one learner of a run; returns paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    learner, config = load_learner(run_dir)
    B = learner.num_learners
    if not 0 <= learner_index < B:
        raise ValueError(f"learner must be in [0, {B - 1}], got {learner_index}")
    out_dir = out_dir or run_dir
    u_max = SETTINGS[config.setting]["u_max"]
    th = torch.linspace(-math.pi, math.pi, resolution, dtype=torch.float64)
    om = torch.linspace(-8 * math.pi, 8 * math.pi, resolution, dtype=torch.float64)
    grid = torch.stack(torch.meshgrid(th, om, indexing="xy"), -1).reshape(-1, 2)
    pts = learner.normalize(grid).expand(B, -1, -1).contiguous()
    V = learner.critic.query(pts).value[learner_index, :, 0].reshape(resolution, resolution)
    pi = learner.actor.query_grid(pts)[learner_index].reshape(resolution, resolution)
    traj = greedy_trajectory(learner, u_max)[learner_index]
    ret = greedy_returns(learner, __import__("dynamlac_torch").PendulumSwingUpEnv(B, u_max), 100)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    ext = [-math.pi, math.pi, om[0].item(), om[-1].item()]
    for ax, data, title, cmap in (
        (axes[0], V, "value V(θ, θ̇)", "viridis"),
        (axes[1], pi, "policy π(θ, θ̇) [V]", "coolwarm"),
    ):
        im = ax.imshow(data.numpy(), origin="lower", extent=ext, aspect="auto", cmap=cmap)
        fig.colorbar(im, ax=ax)
        ax.plot(traj[:, 0].numpy(), traj[:, 1].numpy(), "k.", ms=2)
        ax.set_xlabel("θ [rad] (0 = upright)")
        ax.set_ylabel("θ̇ [rad/s]")
        ax.set_title(title)
    fig.suptitle(
        f"{config.algorithm}, {config.setting}, seed {config.seeds[learner_index]}: "
        f"greedy return {ret[learner_index]:.0f}"
    )
    png = os.path.join(out_dir, "value_policy.png")
    fig.savefig(png + ".tmp.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    os.replace(png + ".tmp.png", png)
    fig, ax = plt.subplots(figsize=(3, 3))
    ax.set_xlim(-1.2, 1.2)
    ax.set_ylim(-1.2, 1.2)
    ax.set_aspect("equal")
    ax.axis("off")
    (line,) = ax.plot([], [], "-o", lw=3)
    text = ax.text(-1.1, 1.05, "", fontsize=8)

    def frame(i):
        t = traj[i, 0].item()
        line.set_data([0, math.sin(t)], [0, math.cos(t)])
        text.set_text(f"t = {0.03 * i:.2f} s")
        return line, text

    anim = FuncAnimation(fig, frame, frames=traj.shape[0], interval=30, blit=True)
    gif = os.path.join(out_dir, "swingup.gif")
    anim.save(gif + ".tmp.gif", writer=PillowWriter(fps=33))
    plt.close(fig)
    os.replace(gif + ".tmp.gif", gif)
    return [png, gif]
