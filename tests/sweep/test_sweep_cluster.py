"""A tiny sweep on a real three-node Ray cluster on this machine, with a worker node killed mid-trial.

The cluster (``ray.cluster_utils.Cluster``): a head with no CPUs (GCS, the driver's node) and two
worker nodes with 1 CPU each, every node its own raylet; health checks every 0.5 s so a dead node
is noticed within seconds. ``rayso sweep`` joins it through ``RAY_ADDRESS`` and runs the
``weight_ratio`` grid (3 trials, 1 CPU each, 2 at a time, ``max_failures: 1``). Once a worker node
has finished one trial and runs another, its raylet is SIGKILLed. The sweep must retry that
trial on the surviving node, finish (exit 0) with every trial in summary.csv once, and record
where each trial ran (``trial.json``'s ``node``, ``sweep.json``'s ``trial_nodes``); finished trials
ran on both worker nodes. Every process the cluster started (and each one its raylets forked)
is gone at the end, killed by PID if it outlived the cluster's shutdown.

Budget: about 1.5-3 minutes on 2 cores (a 3-node start-up, 3 tiny trials plus one retry, the
Figs 3-4 evaluation of 40 games, figures and report). Slow, but it runs in CI.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest
import yaml
from support.sweep import REPO, make_tiny_workers, sweep_command, sweep_env, write_tiny_config

pytestmark = pytest.mark.slow

RUN_TIMEOUT_S = 480
WEIGHTS = (1.0, 3.0, 10.0)
TRIALS = [f"weight_ratio_{i:02d}" for i in range(len(WEIGHTS))]
BUNDLED_WEIGHTS = (1.0, 2.0, 3.0, 5.0, 10.0, 20.0)
# GCS health checks: a killed raylet is declared dead after ~1.5 s instead of ~15 s.
FAST_HEALTH_CHECKS = {
    "health_check_period_ms": 500,
    "health_check_failure_threshold": 3,
    "health_check_timeout_ms": 500,
    "health_check_initial_delay_ms": 0,
}


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state != "Z"


def _descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (from /proc; Ray's workers are forked by the raylet)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    out, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in out:
                out.add(child)
                todo.append(child)
    return out


def _kill(pids: set[int]) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def _node_pids(node) -> set[int]:
    return {info.process.pid for infos in node.all_processes.values() for info in infos if info.process}


def _trial_actors(cluster) -> list[dict]:
    """Tune's trial actors, from the GCS actor table: their state and node."""
    return [
        {"state": a["State"], "node": a["Address"]["NodeID"], "id": a["ActorID"]}
        for a in cluster.global_state.actor_table(None).values()
        if a.get("ActorClassName") == "ImplicitFunc"
    ]


@pytest.fixture(scope="module")
def cluster_sweep(tmp_path_factory):
    return _cluster_run(tmp_path_factory.mktemp("cluster"), WEIGHTS, bundle_size=1)


@pytest.fixture(scope="module")
def cluster_bundles(tmp_path_factory):
    """The same, with the grid's 6 settings in 3 bundles of 2 (``tune.bundle_size: 2``)."""
    return _cluster_run(tmp_path_factory.mktemp("cluster_bundles"), BUNDLED_WEIGHTS, bundle_size=2)


def _cluster_run(root: Path, weights, bundle_size: int) -> SimpleNamespace:
    import ray._private.utils
    from ray._private import ray_constants
    from ray.cluster_utils import Cluster

    workers = make_tiny_workers(root / "tier1")
    config = write_tiny_config(root, workers, weights=weights, max_failures=1, bundle_size=bundle_size)
    sweep = yaml.safe_load(config.read_text())
    sweep["defaults"]["grids"] = ["weight_ratio"]
    sweep["defaults"]["tune"]["max_concurrent_trials"] = 2  # one per worker node
    config.write_text(yaml.safe_dump(sweep))

    started: set[int] = set()
    # Keep this cluster out of /tmp/ray/ray_current_cluster: an address-less ray.init() of
    # another test on this machine must not join it.
    saved_write = ray._private.utils.write_ray_address
    ray._private.utils.write_ray_address = lambda *a, **k: None
    temp_dir = f"/tmp/rayso_mn_{os.getpid()}"
    cluster = proc = killed = returncode = None
    raylets: dict[str, int] = {}
    orphans: set[int] = set()
    log = root / "sweep.log"
    log.touch()
    try:
        cluster = Cluster(
            initialize_head=True,
            head_node_args={
                "num_cpus": 0,
                "include_dashboard": False,
                "temp_dir": temp_dir,
                "_system_config": FAST_HEALTH_CHECKS,
            },
        )
        nodes = [cluster.add_node(num_cpus=1) for _ in range(2)]
        for node in cluster.list_all_nodes():
            started |= _node_pids(node)
        raylets = {n.node_id: n.all_processes[ray_constants.PROCESS_TYPE_RAYLET][0].process.pid for n in nodes}

        env = {**sweep_env(), "RAY_ADDRESS": cluster.address}
        with log.open("w") as out:
            proc = subprocess.Popen(
                sweep_command(config, "tiny"),
                cwd=REPO,
                env=env,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        started.add(proc.pid)
        t0 = time.time()
        while proc.poll() is None and time.time() - t0 < RUN_TIMEOUT_S:
            for pid in list(raylets.values()) + [
                cluster.head_node.all_processes[ray_constants.PROCESS_TYPE_RAYLET][0].process.pid
            ]:
                started |= _descendants(pid)
            if killed is None:
                actors = _trial_actors(cluster)
                for node_id, pid in raylets.items():
                    mine = [a for a in actors if a["node"] == node_id]
                    if any(a["state"] == "DEAD" for a in mine) and any(a["state"] == "ALIVE" for a in mine):
                        forked = _descendants(pid)
                        os.kill(pid, signal.SIGKILL)  # the node dies under a running trial
                        killed = SimpleNamespace(node_id=node_id, pid=pid, forked=forked, at=time.time() - t0)
                        break
            time.sleep(0.25)
        returncode = proc.poll()
        # What the dead node had forked must die with it (a worker notices its raylet is gone).
        deadline = time.time() + 20
        while killed is not None and time.time() < deadline and any(_alive(p) for p in killed.forked):
            time.sleep(0.25)
        orphans = {p for p in killed.forked if _alive(p)} if killed is not None else set()
    finally:
        if proc is not None and proc.poll() is None:
            _kill({proc.pid})
            proc.wait(timeout=30)
        if cluster is not None:
            try:
                cluster.shutdown()
            finally:
                ray._private.utils.write_ray_address = saved_write
        else:
            ray._private.utils.write_ray_address = saved_write
        time.sleep(1)
        survivors = {p for p in started if _alive(p)}
        _kill(survivors)
        shutil.rmtree(temp_dir, ignore_errors=True)  # the cluster's session folders and logs
    return SimpleNamespace(
        root=root,
        log=log.read_text(),
        returncode=returncode,
        killed=killed,
        raylets=raylets,
        orphans=orphans,
        survivors=survivors,
        storage=root / "checkpoints" / "tiny" / "sweep",
        results=root / "results" / "tiny",
    )


def test_a_worker_node_was_killed_under_a_running_trial(cluster_sweep):
    assert cluster_sweep.killed is not None, cluster_sweep.log[-3000:]


def test_sweep_finishes_with_every_trial_once(cluster_sweep):
    assert cluster_sweep.returncode == 0, cluster_sweep.log[-4000:]
    summary = pd.read_csv(cluster_sweep.results / "summary.csv")
    assert sorted(set(summary["trial"])) == TRIALS
    assert not summary.duplicated(["grid", "trial", "manager"]).any()
    assert len(summary) == 2 * len(TRIALS)  # learned + random per trial
    record = json.loads((cluster_sweep.results / "sweep.json").read_text())
    assert record["finished"] == len(TRIALS) and record["errored"] == []
    assert [r["trial"] for r in record["trial_nodes"]] == TRIALS  # one record per trial, none twice


def test_trials_ran_on_both_worker_nodes(cluster_sweep):
    record = json.loads((cluster_sweep.results / "sweep.json").read_text())
    nodes = [r["node_id"] for r in record["trial_nodes"]]
    assert set(nodes) <= set(cluster_sweep.raylets), nodes
    assert len(set(nodes)) == 2, nodes


def test_the_killed_trial_was_retried_on_the_surviving_node(cluster_sweep):
    killed = cluster_sweep.killed
    survivor = next(n for n in cluster_sweep.raylets if n != killed.node_id)
    failed = [d for d in cluster_sweep.storage.glob("*/weight_ratio_*") if (d / "error.txt").is_file()]
    assert len(failed) == 1, failed  # exactly the trial that ran on the killed node
    error = (failed[0] / "error.txt").read_text()
    assert "ActorDiedError" in error or "node" in error.lower(), error[-1000:]
    trial = failed[0].name.split("_w=")[0]
    record = json.loads((cluster_sweep.results / "sweep.json").read_text())
    where = {r["trial"]: r["node_id"] for r in record["trial_nodes"]}
    assert where[trial] == survivor
    assert "1 retried" in cluster_sweep.log


def test_console_has_one_line_per_stage_and_the_tensorboard_command(cluster_sweep):
    lines = [line for line in cluster_sweep.log.splitlines() if line and not line[0].isspace()]
    firsts = {
        stage: next((i for i, line in enumerate(lines) if line.startswith(stage)), None)
        for stage in (
            "Ray dashboard:",
            "Tier I:",
            "weight_ratio: 3 trials ->",
            "weight_ratio: 3/3 trials [",
            "weight_ratio: 3 finished, 0 errored",
            "Figs 3-4:",
            "figures:",
            "report:",
            "learning curves: tensorboard --logdir ",
        )
    }
    assert None not in firsts.values(), firsts
    assert list(firsts.values()) == sorted(firsts.values()), firsts  # in pipeline order
    assert "weight_ratio: 3 finished, 0 errored" in lines[firsts["weight_ratio: 3 finished, 0 errored"]]
    assert "on 2 nodes" in lines[firsts["weight_ratio: 3 finished, 0 errored"]]
    # Tune's own boxes and per-trial configs stay off without --verbose.
    assert "Configuration for experiment" not in cluster_sweep.log
    assert "started with configuration" not in cluster_sweep.log
    logdir = Path(lines[firsts["learning curves: tensorboard --logdir "]].split("--logdir ")[1].split()[0])
    assert logdir == cluster_sweep.storage


def test_every_trial_has_tensorboard_learning_curves(cluster_sweep):
    from support.tensorboard import scalar_tags

    for trial in TRIALS:
        (folder,) = cluster_sweep.storage.glob(f"*/{trial}_*")
        events = sorted(folder.glob("events.out.tfevents.*"))
        assert events, trial
        tags = scalar_tags(events[-1])  # the attempt that finished
        assert len(tags["ray/tune/train/iterations"]) >= 2, (trial, sorted(tags))  # a curve, not a point
        assert "ray/tune/train/episode_return_mean" in tags


def test_no_process_outlives_the_test(cluster_sweep):
    assert not cluster_sweep.orphans, f"left by the killed node: {cluster_sweep.orphans}"
    assert not cluster_sweep.survivors, f"outlived the cluster's shutdown (killed now): {cluster_sweep.survivors}"


def test_bundles_run_on_the_cluster_and_a_killed_bundle_is_retried_on_the_survivor(cluster_bundles):
    """A bundle is one Tune trial: Tune spreads the bundles over the nodes and retries the one a
    dead node was running, which then trains and evaluates its members on the surviving node."""
    run = cluster_bundles
    assert run.killed is not None, run.log[-3000:]
    assert run.returncode == 0, run.log[-4000:]
    members = [f"weight_ratio_{i:02d}" for i in range(len(BUNDLED_WEIGHTS))]
    summary = pd.read_csv(run.results / "summary.csv")
    assert sorted(set(summary["trial"])) == members and len(summary) == 2 * len(members)
    record = json.loads((run.results / "sweep.json").read_text())
    assert [r["trial"] for r in record["trial_nodes"]] == members
    nodes = {r["trial"]: r["node_id"] for r in record["trial_nodes"]}
    assert set(nodes.values()) == set(run.raylets), nodes  # bundles ran on both worker nodes
    failed = [d for d in run.storage.glob("*/weight_ratio_bundle_*") if (d / "error.txt").is_file()]
    assert len(failed) == 1, failed
    (ckpt,) = failed[0].glob("checkpoint_*")
    survivor = next(n for n in run.raylets if n != run.killed.node_id)
    for member in json.loads((ckpt / "bundle.json").read_text())["members"]:
        assert nodes[member] == survivor
    assert "weight_ratio: 6 trials in 3 bundles" in run.log and "1 retried" in run.log
