"""``dynamlac show``: value function and policy heat maps with the greedy trajectory, and a GIF."""

from __future__ import annotations

import json
import math
import os

import torch

from ..envs import PendulumSwingUpEnv
from ..learner import ActorCriticLearner
from ..trainers import SETTINGS
from .files import atomic_path
from .runner import RunConfig

__all__ = ["load_learner", "show"]

#: the heat maps' velocity axis, ±OMEGA_RANGE rad/s (the swing-up stays well inside it)
OMEGA_RANGE = 8 * math.pi
#: figure sizes (inches) and resolutions (dots per inch) of the PNG and the GIF
MAP_FIGSIZE, MAP_DPI = (11, 4.2), 110
GIF_FIGSIZE = (3, 3)


def load_learner(run_dir: str) -> tuple[ActorCriticLearner, RunConfig]:
    """Rebuild the learners of a run directory from its config and latest checkpoint."""
    with open(os.path.join(run_dir, "config.json")) as f:
        config = RunConfig.from_dict(json.load(f))
    if config.is_deep:
        raise ValueError(
            f"{run_dir!r} holds {config.algorithm}, a torchrl baseline: `dynamlac show` draws "
            "the LLR learners' memories only"
        )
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
def greedy_trajectory(
    learner: ActorCriticLearner, env: PendulumSwingUpEnv
) -> tuple[torch.Tensor, torch.Tensor]:
    """One greedy episode of every learner on ``env``: states [B, T + 1, 2] (start included)
    and greedy returns [B] (the learning-curve value, spec §13.1)."""
    td = env.rollout(env.max_steps, policy=learner.greedy_module(), break_when_any_done=False)
    states = torch.cat([td["observation"][:, :1], td["next", "observation"]], dim=1)
    return states, td["next", "reward"].sum(dim=(1, 2))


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
    env = PendulumSwingUpEnv(B, SETTINGS[config.setting]["u_max"])
    th = torch.linspace(-math.pi, math.pi, resolution, dtype=torch.float64)
    om = torch.linspace(-OMEGA_RANGE, OMEGA_RANGE, resolution, dtype=torch.float64)
    grid = torch.stack(torch.meshgrid(th, om, indexing="xy"), -1).reshape(-1, 2)
    pts = learner.normalize(grid).expand(B, -1, -1).contiguous()
    V = learner.critic.query(pts).value[learner_index, :, 0].reshape(resolution, resolution)
    pi = learner.actor.query_grid(pts)[learner_index].reshape(resolution, resolution)
    states, ret = greedy_trajectory(learner, env)
    traj = states[learner_index]
    fig, axes = plt.subplots(1, 2, figsize=MAP_FIGSIZE)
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
    with atomic_path(png, ".png") as tmp:
        fig.savefig(tmp, dpi=MAP_DPI, bbox_inches="tight")
    plt.close(fig)
    fig, ax = plt.subplots(figsize=GIF_FIGSIZE)
    ax.set_xlim(-1.2, 1.2)
    ax.set_ylim(-1.2, 1.2)
    ax.set_aspect("equal")
    ax.axis("off")
    (line,) = ax.plot([], [], "-o", lw=3)
    text = ax.text(-1.1, 1.05, "", fontsize=8)

    def frame(i):
        t = traj[i, 0].item()
        line.set_data([0, math.sin(t)], [0, math.cos(t)])
        text.set_text(f"t = {env.dt * i:.2f} s")
        return line, text

    # Real time: one frame per control period.
    ms = 1000 * env.dt
    anim = FuncAnimation(fig, frame, frames=traj.shape[0], interval=ms, blit=True)
    gif = os.path.join(out_dir, "swingup.gif")
    with atomic_path(gif, ".gif") as tmp:
        anim.save(tmp, writer=PillowWriter(fps=round(1000 / ms)))
    plt.close(fig)
    return [png, gif]
