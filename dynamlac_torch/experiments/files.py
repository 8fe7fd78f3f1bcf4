"""Atomic result files: every file the package writes appears whole or not at all.

A writer gets a temporary path next to the target (same directory, so the final rename is
atomic on POSIX and Windows), writes it, and :func:`atomic_path` flushes it to disk and renames
it over the target; on an error the temporary file is removed and the target is untouched.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from typing import Any

__all__ = ["atomic_path", "atomic_torch_save", "atomic_write_text"]


@contextmanager
def atomic_path(path: str, suffix: str = "") -> Iterator[str]:
    """Yield a temporary path for ``path``; on success it replaces ``path`` atomically.

    Args:
        suffix: appended to the temporary name, for writers that infer the format from it
            (``".png"`` for ``savefig``, ``".gif"`` for an animation).
    """
    tmp = f"{path}.tmp.{os.getpid()}{suffix}"
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with suppress(FileNotFoundError):
            os.remove(tmp)
        raise


def atomic_write_text(path: str, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "w") as f:
        f.write(text)


def atomic_torch_save(obj: Any, path: str) -> None:
    """``torch.save(obj)`` to ``path`` atomically."""
    import torch

    with atomic_path(path) as tmp:
        torch.save(obj, tmp)
