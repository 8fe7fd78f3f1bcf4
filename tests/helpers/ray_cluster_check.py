"""Run inside a network namespace that has only the loopback (``unshare -n``): start a
two-node Ray cluster on 127.0.0.1, run tiny sweeps on it and on the local backend, print JSON.

    unshare -n sh -c 'ip link set lo up && python ray_cluster_check.py WORKDIR PORT TEMPDIR'
    python ray_cluster_check.py --stop TEMPDIR      # kills that cluster's processes, if any

Everything Ray starts lives in that namespace, so none of its traffic can leave the machine;
the cluster's processes (found by their ``--temp-dir``) are killed at the end.
"""

import json
import os
import subprocess
import sys
import warnings


def sh(*args, env=None):
    return subprocess.run(args, env=env, capture_output=True, text=True, check=False)


#: set, to the cluster's temp dir, in the environment of every process the cluster starts
MARK = "DYNAMLAC_RAY_CHECK_CLUSTER"


def stop_cluster(temp_dir: str) -> int:
    """Kill every process of the cluster started with ``--temp-dir temp_dir`` — found by that
    directory on its command line or by the :data:`MARK` variable in its environment (Ray's
    agents rename their process titles) — and only those: another Ray is left alone."""
    import signal

    killed = 0
    mark = f"{MARK}={temp_dir}".encode()
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
            with open(f"/proc/{pid}/environ", "rb") as f:
                environ = f.read().split(b"\0")
        except OSError:
            continue
        if temp_dir in cmd or mark in environ:
            try:
                os.kill(int(pid), signal.SIGKILL)
                killed += 1
            except OSError:
                pass
    return killed


def main(work: str, port: str, temp_dir: str) -> None:
    # The cluster is alone in its network namespace: token authentication is turned off for
    # the nodes, this driver and the CLI it starts alike.
    os.environ["RAY_AUTH_MODE"] = "disabled"
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    from dynamlac_torch.experiments import run_sweep
    from dynamlac_torch.experiments.grids import Cell
    from dynamlac_torch.experiments.runner import TEST_EXIT_ENV
    from dynamlac_torch.experiments.sweep import SweepError

    address = f"127.0.0.1:{port}"
    marker = os.path.join(work, "worker-died")
    open(marker, "w").close()  # present: no worker exits until it is removed
    env = dict(os.environ)
    env[TEST_EXIT_ENV] = marker  # inherited by the raylets, hence by every Ray worker
    env[MARK] = temp_dir  # ... as is this, by which stop_cluster finds them all
    cells = [Cell("fig2a", "sac", "hard", 2), Cell("fig2a", "dyna_mlac", "hard", 2, 2)]
    out = {}
    common = dict(seeds=2, jobs=2, progress=False, cells=cells)

    def table(d):
        with open(os.path.join(d, "rise_times.csv")) as f:
            return f.read()

    def curves(d):
        return {c.name: open(os.path.join(d, "cells", c.name, "curves.csv")).read() for c in cells}

    try:
        head = sh(
            "ray", "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}",
            f"--temp-dir={temp_dir}", "--num-cpus=1", "--include-dashboard=false",
            "--disable-usage-stats", env=env,
        )  # fmt: skip
        node = sh(
            "ray", "start", f"--address={address}", "--node-ip-address=127.0.0.1",
            "--num-cpus=1", "--disable-usage-stats", env=env,
        )  # fmt: skip
        out["started"] = [head.returncode, node.returncode]
        if head.returncode or node.returncode:
            out["start_log"] = (head.stdout + head.stderr + node.stdout + node.stderr)[-3000:]
            return
        local = os.path.join(work, "local")
        run_sweep("fig2a", local, **common)
        # (a) the same grid on the cluster
        ray_a = os.path.join(work, "ray_a")
        run_sweep("fig2a", ray_a, backend="ray", address=address, **common)
        import ray

        ray.init(address=address, log_to_driver=False)
        out["nodes"] = sorted(n["NodeManagerAddress"] for n in ray.nodes() if n["Alive"])
        ray.shutdown()
        out["a_identical"] = table(ray_a) == table(local) and curves(ray_a) == curves(local)
        # (b) a worker dies after its first checkpoint; the retried task resumes and finishes
        os.remove(marker)
        ray_b = os.path.join(work, "ray_b")
        run_sweep("fig2a", ray_b, backend="ray", address=address, **common)
        out["b_worker_died"] = os.path.exists(marker)
        out["b_identical"] = table(ray_b) == table(local) and curves(ray_b) == curves(local)
        # (c) without retries the CLI names the failed cell; the other one finishes
        os.remove(marker)
        ray_c = os.path.join(work, "ray_c")
        cli = sh(
            sys.executable, "-m", "dynamlac_torch.cli", "sweep", "fig2a", "--quick",
            "--seeds", "1", "--max-episodes", "1", "--backend", "ray", "--address", address,
            "--retries", "0", "--quiet", "--out", ray_c,
        )  # fmt: skip
        out["c_returncode"] = cli.returncode
        out["c_stderr"] = cli.stderr[-2000:]
        # (e) the CLI: the quick grid (capped at one episode) on Ray and locally
        cli_out = {}
        for backend in ("local", "ray"):
            d = os.path.join(work, f"cli_{backend}")
            extra = ["--address", address] if backend == "ray" else []
            res = sh(
                sys.executable, "-m", "dynamlac_torch.cli", "sweep", "fig2a", "--quick",
                "--seeds", "1", "--max-episodes", "1", "--backend", backend, *extra,
                "--quiet", "--out", d,
            )  # fmt: skip
            cli_out[backend] = (res.returncode, table(d) if res.returncode == 0 else res.stderr)
        out["e_identical"] = cli_out["local"] == cli_out["ray"] and cli_out["ray"][0] == 0
        # (d) sharded (one learner per task) equals unsharded, bit for bit
        open(marker, "w").close()
        ray_d = os.path.join(work, "ray_d")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            run_sweep("fig2a", ray_d, backend="ray", address=address, shard_seeds=1, **common)
        out["d_identical"] = table(ray_d) == table(local) and curves(ray_d) == curves(local)
    except SweepError as err:
        out["sweep_error"] = str(err)
    finally:
        out["stopped_processes"] = stop_cluster(temp_dir)
        print("RESULT " + json.dumps(out))


if __name__ == "__main__":
    if sys.argv[1] == "--stop":
        stop_cluster(sys.argv[2])
    else:
        main(sys.argv[1], sys.argv[2], sys.argv[3])
