"""Process-wide numerics for reproducible runs: one intra-op thread, MKL's strict CNR mode.

The learners of a batch are independent, and their curves are meant to be independent of their
batch position bit for bit (so a cell can be split over processes and merged). On some CPUs
(measured: AMD EPYC with torch 2.13's MKL) LAPACK's least-squares solver takes code paths that
depend on each matrix's memory alignment, hence on its position in the batch, unless MKL's
conditional numerical reproducibility is on (``MKL_CBWR=AUTO,STRICT``); then learner b of a
batch equals the same seed run alone. MKL reads the variable once, when it initialises, which
importing tensordict (or torchrl) already does. So ``import dynamlac_torch`` requests it
(``os.environ.setdefault``) before it imports either; a program that imported tensordict first,
or wants another mode, sets ``MKL_CBWR`` in its environment. Costs: none measurable on this
package's small solves; a program's own large MKL products may run somewhat slower in CNR mode.
"""

from __future__ import annotations

import torch

__all__ = ["set_reproducible_numerics"]


def set_reproducible_numerics(threads: int = 1) -> None:
    """Use ``threads`` intra-op threads. (``MKL_CBWR`` is requested once, by the package's
    import; child processes inherit it with the environment.)"""
    torch.set_num_threads(threads)
