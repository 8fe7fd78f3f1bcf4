"""torchrl's own checkpointing on our Trainer: saves and stops happen at episode ends only, and
a trainer restored with ``load_from_file`` (or torchrl's Hydra ``instantiate_trainer`` with
``resume``) continues the run bit for bit."""

import os

import pytest
import torch
from torchrl.checkpoint import Checkpoint

from dynamlac_torch.trainers import make_trainer

KW = dict(num_learners=2, episodes=3, progress_bar=False)  # 2 learners × 100 steps an episode


def _stop_at(trainer, frames: int) -> None:
    """Ask ``trainer`` to stop once it has collected ``frames`` frames (inside an episode)."""

    def hook(*_):
        if trainer.collected_frames == frames:
            trainer.request_stop("test")

    trainer.register_op("post_steps", hook)


@pytest.mark.parametrize("algo, planning", [("dyna_mlac", 2), ("mlac", None)])
def test_stop_inside_an_episode_saves_at_its_end_and_resumes_bit_for_bit(tmp_path, algo, planning):
    kw = dict(KW, planning_steps=planning) if planning else KW
    ref = make_trainer(algo, **kw)
    ref.train()
    path = str(tmp_path / "ckpt")
    first = make_trainer(algo, checkpoint=Checkpoint(), save_trainer_file=path, **kw)
    first.save_trainer_interval = 10**9  # no periodic save: only the stop's final one
    _stop_at(first, 250)  # step 25 of episode 2
    first.train()
    assert first.collected_frames == 400  # episode 2 was finished, not cut
    assert first.learning_curves.shape == (2, 2)
    assert os.path.isdir(path)
    resumed = make_trainer(algo, checkpoint=Checkpoint(), save_trainer_file=path, **kw)
    resumed.load_from_file(path)
    assert resumed.collected_frames == 400
    torch.testing.assert_close(resumed.learning_curves, ref.learning_curves[:, :2], rtol=0, atol=0)
    resumed.train()
    assert torch.equal(resumed.learning_curves, ref.learning_curves)


def test_periodic_saves_land_on_episode_ends(tmp_path):
    trainer = make_trainer(
        "sac",
        checkpoint=Checkpoint(),
        save_trainer_file=str(tmp_path / "ckpt"),
        save_trainer_interval=150,  # elapses inside episodes 1 and 2
        **KW,
    )
    saved = []
    write = trainer._save_trainer
    trainer._save_trainer = lambda: (saved.append(trainer.collected_frames), write())[1]
    trainer.train()
    assert saved == [200, 400, 600]


def test_save_inside_an_episode_is_refused(tmp_path):
    trainer = make_trainer("sac", checkpoint=Checkpoint(), save_trainer_file=str(tmp_path), **KW)
    trainer.collected_frames = 6  # 3 steps into the first episode
    with pytest.raises(RuntimeError, match="episode end.*max_steps = 200"):
        trainer.save_trainer(force_save=True)
    assert not trainer.at_episode_end
    trainer.collected_frames = 200
    assert trainer.at_episode_end


def test_request_stop_before_training_runs_the_first_episode():
    trainer = make_trainer("sac", **KW)
    trainer.request_stop("before training")  # torchrl would stop after one step
    trainer.train()
    assert trainer.collected_frames == 200 and trainer.learning_curves.shape == (2, 1)


def test_hydra_resume_with_torchrl_entry_point(tmp_path):
    pytest.importorskip("hydra")
    from hydra import compose, initialize_config_dir
    from torchrl.trainers.algorithms.configs.entrypoint import instantiate_trainer

    import dynamlac_torch.configs  # noqa: F401

    conf = os.path.join(os.path.dirname(os.path.dirname(__file__)), "dynamlac_torch", "conf")
    ckpt = str(tmp_path / "ckpt")
    common = [
        "trainers=dyna_mlac",
        "trainer.env.num_envs=1",
        "trainer.episodes=2",
        "trainer.dyna.planning_steps=1",
        "+checkpoint@trainer.checkpoint=base",
        f"trainer.save_trainer_file={ckpt}",
    ]
    with initialize_config_dir(version_base="1.3", config_dir=conf):
        whole = instantiate_trainer(compose("train", overrides=common))
        whole.train()
        first = instantiate_trainer(compose("train", overrides=common))
        _stop_at(first, 50)  # inside episode 1
        first.train()
        assert first.collected_frames == 100
        resumed = instantiate_trainer(compose("train", overrides=[*common, f"resume={ckpt}"]))
    assert resumed.collected_frames == 100
    resumed.train()
    assert torch.equal(resumed.learning_curves, whole.learning_curves)
