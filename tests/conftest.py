import torch

# Small-tensor workloads are several times faster single-threaded on this machine
# (see shared/notes/torchrl-0.15.md §1); the library's entry points do the same.
torch.set_num_threads(1)


class _Interrupted(Exception):
    pass


def run_interrupted(config, out_dir, *, after: int = 1, **kwargs) -> None:
    """``run(config, out_dir)`` killed right after episode ``after`` was checkpointed (as a
    crash would leave it): the checkpoint is there, the summary is not."""
    import pytest

    from dynamlac_torch.experiments import run

    def stop(e):
        if e == after:
            raise _Interrupted

    with pytest.raises(_Interrupted):
        run(config, str(out_dir), on_episode=stop, **kwargs)
