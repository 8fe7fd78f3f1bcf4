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


def _documented_commands(path: str) -> list[str]:
    """The ``dynamlac ...`` command lines of a page's code blocks (README fences, indented rst
    blocks), backslash continuations joined and trailing ``# comments`` dropped."""
    with open(path) as f:
        lines = f.read().splitlines()
    if path.endswith(".md"):
        code, fence = [], False
        for line in lines:
            if line.startswith("```"):
                fence = not fence
            elif fence:
                code.append(line.strip())
    else:  # rst: literal and code blocks are indented by three spaces or more
        code = [line.strip() for line in lines if line.startswith("   ")]
    commands, buf = [], ""
    for line in code:
        if not buf and not line.startswith("dynamlac "):
            continue
        buf = f"{buf} {line}" if buf else line
        if buf.endswith("\\"):
            buf = buf[:-1].rstrip()
            continue
        commands.append(buf.split(" #")[0].strip())
        buf = ""
    return commands


def test_documented_commands_parse():
    """Every ``dynamlac`` command written in README.md and docs/*.rst is accepted by the CLI's
    parser (options renamed or removed would otherwise rot in the docs)."""
    import glob
    import shlex

    from dynamlac_torch.cli import build_parser

    pages = [
        os.path.join(ROOT, "README.md"),
        *sorted(glob.glob(os.path.join(ROOT, "docs", "*.rst"))),
    ]
    seen = 0
    for page in pages:
        for command in _documented_commands(page):
            # In a SLURM array job the task index is an integer (docs/cluster.rst).
            argv = shlex.split(command.replace("$SLURM_ARRAY_TASK_ID", "0"))[1:]
            try:
                build_parser().parse_args(argv)
            except SystemExit:
                pytest.fail(f"{os.path.relpath(page, ROOT)}: the CLI rejects {command!r}")
            seen += 1
    assert seen >= 20  # the pages' commands were found (README alone has 7)
