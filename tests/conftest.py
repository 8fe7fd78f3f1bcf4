from dynamlac_torch.numerics import set_reproducible_numerics  # imported first: sets MKL_CBWR

# Small-tensor workloads are several times faster single-threaded, and batch invariance bit for
# bit needs MKL's strict CNR mode on some CPUs (see dynamlac_torch/numerics.py); the library's
# entry points do the same.
set_reproducible_numerics()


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
