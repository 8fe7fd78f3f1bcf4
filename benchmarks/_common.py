"""Shared helpers for the benchmark scripts (timing, machine description, table output)."""

from __future__ import annotations

import math
import os
import platform
import time

import torch


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores, torch {torch.__version__}, "
        f"{torch.get_num_threads()} intra-op thread(s), Python {platform.python_version()}"
    )


def time_per_call(fn, *, min_time: float = 0.3, warmup: int = 3) -> float:
    """Median-of-3 seconds per call of ``fn`` (each run repeats it for ≥ ``min_time``)."""
    for _ in range(warmup):
        fn()
    runs = []
    for _ in range(3):
        n, t0 = 0, time.perf_counter()
        while True:
            fn()
            n += 1
            dt = time.perf_counter() - t0
            if dt >= min_time:
                break
        runs.append(dt / n)
    return sorted(runs)[1]


def print_table(title: str, header: list[str], rows: list[list], out: str | None = None) -> str:
    """Print a markdown table; with ``out``, also write it there atomically."""
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(header)]
    lines = [
        f"## {title}",
        "",
        "| " + " | ".join(h.ljust(w) for h, w in zip(header, widths, strict=False)) + " |",
        "|" + "|".join("-" * (w + 2) for w in widths) + "|",
    ]
    for r in rows:
        lines.append(
            "| " + " | ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=False)) + " |"
        )
    text = "\n".join(lines) + "\n"
    print(text, flush=True)
    if out:
        write_atomic(out, text)
    return text


def write_atomic(path: str, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename (never half a file)."""
    # Imported here: the timing workers of --versions import older checkouts without it.
    from dynamlac_torch.experiments.files import atomic_write_text

    atomic_write_text(path, text)


def parse_versions(specs: list[str]) -> list[tuple[str, str]]:
    """``NAME=DIR`` pairs: other checkouts of the package to time in the same run."""
    out = []
    for spec in specs:
        name, sep, path = spec.partition("=")
        if not sep or not name or not os.path.isdir(os.path.join(path, "dynamlac_torch")):
            raise SystemExit(f"--versions: expected NAME=DIR with DIR/dynamlac_torch, got {spec!r}")
        out.append((name, os.path.abspath(path)))
    return out


def time_in_version(script: str, src: str, args: list[str]) -> float:
    """Run ``script --worker ARGS`` with the package imported from checkout ``src``; it prints
    one number (the timing), which is returned. Used to time an older version in the same run."""
    import subprocess
    import sys

    env = dict(os.environ, PYTHONPATH=src + os.pathsep + os.environ.get("PYTHONPATH", ""))
    res = subprocess.run(
        [sys.executable, script, "--worker", *args],
        env=env,
        check=True,
        capture_output=True,
        text=True,
        cwd=src,
    )
    return float(res.stdout.strip().splitlines()[-1])


def fastest_interleaved(repeat: int, timers: list) -> list[float]:
    """Call every timer (a no-argument function returning a time) ``repeat`` times, in turn,
    and keep each one's fastest result: interleaving spreads a noisy machine's slow spells
    over all the columns of a row instead of one."""
    best = [math.inf] * len(timers)
    for _ in range(repeat):
        best = [min(b, timer()) for b, timer in zip(best, timers, strict=True)]
    return best
