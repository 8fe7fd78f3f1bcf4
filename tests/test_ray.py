"""The Ray backend on a real two-node Ray cluster on this machine (the [ray] extra).

The cluster runs inside a network namespace with only the loopback (``unshare -n``), so none of
Ray's traffic can leave the machine whatever interfaces its servers listen on, and every Ray
process the check starts is killed at the end (found by its temp dir; another Ray running on the
machine is left alone), also when the check times out.
"""

import json
import os
import shutil
import socket
import subprocess
import sys

import pytest

ray = pytest.importorskip("ray", reason="the Ray backend needs the [ray] extra")

pytestmark = pytest.mark.ray

HELPER = os.path.join(os.path.dirname(__file__), "helpers", "ray_cluster_check.py")


def _netns_available() -> bool:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return False
    probe = subprocess.run(
        ["unshare", "-n", "sh", "-c", "ip link set lo up"], capture_output=True, check=False
    )
    return probe.returncode == 0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster_result(tmp_path_factory):
    if not _netns_available():
        pytest.skip("needs `unshare -n` (a loopback-only network namespace) to run Ray")
    work = tmp_path_factory.mktemp("ray")
    port = _free_port()
    # Ray's sockets live under its temp dir (a short path: unix socket names are limited);
    # its processes name it on their command lines, which is how they are found and stopped.
    temp_dir = f"/tmp/dlray-{os.getpid()}-{port}"
    cmd = f"ip link set lo up && exec {sys.executable} {HELPER} {work} {port} {temp_dir}"
    try:
        proc = subprocess.run(
            ["unshare", "-n", "sh", "-c", cmd],
            capture_output=True,
            text=True,
            timeout=2400,  # ≈ 10 min next to two other jobs on 2 cores; ≈ 4 min alone
            check=False,
        )
    finally:  # also after a timeout: no process of this cluster survives the test
        subprocess.run([sys.executable, HELPER, "--stop", temp_dir], check=False)
        shutil.rmtree(temp_dir, ignore_errors=True)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert lines, f"no result (rc {proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    result = json.loads(lines[-1][len("RESULT ") :])
    assert result.get("started") == [0, 0], result
    assert result["stopped_processes"] > 0  # the cluster's processes were found and stopped
    assert "sweep_error" not in result, result["sweep_error"]
    return result


def test_two_nodes_on_the_loopback(cluster_result):
    assert cluster_result["nodes"] == ["127.0.0.1", "127.0.0.1"]


def test_ray_grid_equals_local_grid(cluster_result):
    assert cluster_result["a_identical"]


def test_worker_that_dies_is_retried_and_the_result_is_unchanged(cluster_result):
    assert cluster_result["b_worker_died"] and cluster_result["b_identical"]


def test_without_retries_the_cli_names_the_failed_cell(cluster_result):
    assert cluster_result["c_returncode"] == 1
    err = cluster_result["c_stderr"]
    assert "1 of 6 tasks failed" in err and "_hard" in err, err


def test_cli_quick_grid_on_ray_equals_local(cluster_result):
    assert cluster_result["e_identical"]


def test_sharded_cells_equal_unsharded(cluster_result):
    assert cluster_result["d_identical"]


def test_backend_ray_without_ray_names_the_extra(monkeypatch, tmp_path, capsys):
    import builtins

    import dynamlac_torch.experiments.sweep  # noqa: F401  (imported before ray is hidden)
    from dynamlac_torch.cli import main

    real = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray" or name.startswith("ray."):
            raise ModuleNotFoundError("No module named 'ray'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    rc = main(["sweep", "fig2a", "--max-episodes", "1", "--seeds", "1", "--backend", "ray",
               "--quiet", "--out", str(tmp_path / "s")])  # fmt: skip
    assert rc == 2
    assert "pip install 'dynamlac-torch[ray]'" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()  # refused before anything was written
