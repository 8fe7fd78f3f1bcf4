"""The Sphinx docs build without warnings (sphinx-build -W)."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_docs_build_without_warnings(tmp_path):
    pytest.importorskip("sphinx")
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-W",
            "-q",
            "-b",
            "html",
            os.path.join(ROOT, "docs"),
            str(tmp_path / "html"),
        ],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "html" / "reproduction.html").exists()


def _code_blocks(path: str) -> list[str]:
    """The ``.. code-block:: python`` bodies of an rst page, dedented."""
    import textwrap

    with open(path) as f:
        lines = f.read().splitlines()
    blocks = []
    i = 0
    while i < len(lines):
        if lines[i].strip() == ".. code-block:: python":
            i += 1
            body = []
            while i < len(lines) and (not lines[i].strip() or lines[i].startswith("   ")):
                body.append(lines[i])
                i += 1
            blocks.append(textwrap.dedent("\n".join(body)))
        else:
            i += 1
    return blocks


def test_torchrl_page_runs_as_written():
    """docs/torchrl.rst: every code block, in order, in one namespace."""
    blocks = _code_blocks(os.path.join(ROOT, "docs", "torchrl.rst"))
    assert len(blocks) >= 6
    namespace: dict = {"__name__": "docs_torchrl"}
    for block in blocks:
        exec(compile(block, "docs/torchrl.rst", "exec"), namespace)
