"""The cluster recipes in cluster/ are valid for the tools that read them and sized for the study.

- cluster/aws.yaml: Ray's cluster launcher fills it out and validates it exactly as `ray up`
  does (``prepare_config`` + ``validate_config``: the JSON schema shipped in the ray package plus
  its cross-checks); a misspelt key is rejected the same way (so the check has teeth).
- cluster/rayjob.yaml: the fields KubeRay's RayJob needs (apiVersion ray.io/v1, kind RayJob,
  spec.entrypoint, spec.rayClusterSpec with a head group and worker groups whose pod templates
  name containers with images), an entrypoint that `rayso sweep --profile paper` parses with an
  s3:// storage path, and worker CPUs enough to run every paper trial at once.
"""

from __future__ import annotations

import copy
import shlex

import jsonschema
import pytest
import yaml
from support.sweep import REPO

from rayso.cli import build_parser
from rayso.cli import main as cli
from rayso.sweep.config import plan
from rayso.sweep.run import with_bundle_size, with_concurrency

CLUSTER = REPO / "cluster"


def _paper_trials() -> int:
    return plan("paper").num_trials


def _tune_trials(args) -> int:
    """The Tune trials (bundles) of the largest grid of the sweep these arguments start."""
    p = with_bundle_size(with_concurrency(plan(args.profile), args.max_concurrent_trials), args.bundle_size)
    return max(len(p.bundles(g)) if p.config.tune.bundle_size > 1 else len(p.points[g]) for g in p.points)


def _all_at_once(args) -> bool:
    """Whether the sweep these arguments start lets every trial run at the same time."""
    p = with_concurrency(plan(args.profile), args.max_concurrent_trials)
    limit = p.config.tune.max_concurrent_trials
    return limit is None or limit >= p.num_trials


def _sweep_args(command: str):
    """The `rayso sweep ...` part of a shell command line, parsed by rayso's own CLI."""
    for part in command.split("&&"):
        words = shlex.split(part)
        if words[:2] == ["rayso", "sweep"]:
            return build_parser().parse_args(words[1:])
    raise AssertionError(f"no `rayso sweep` in {command!r}")


@pytest.fixture(scope="module")
def aws():
    return yaml.safe_load((CLUSTER / "aws.yaml").read_text())


@pytest.fixture(scope="module")
def rayjob():
    return yaml.safe_load((CLUSTER / "rayjob.yaml").read_text())


def test_launcher_yaml_validates_against_rays_schema(aws):
    from ray.autoscaler._private.util import prepare_config, validate_config

    validate_config(prepare_config(copy.deepcopy(aws)))
    bad = copy.deepcopy(aws)
    bad["available_node_types"]["ray.worker.trials"]["max_worker"] = 3  # misspelt
    with pytest.raises(jsonschema.ValidationError):
        validate_config(prepare_config(bad))


def test_launcher_yaml_is_sized_for_the_paper_study(aws):
    assert aws["provider"]["type"] == "aws"
    head = aws["available_node_types"][aws["head_node_type"]]
    assert head["resources"]["CPU"] == 0  # the head runs no trials
    workers = [t for name, t in aws["available_node_types"].items() if name != aws["head_node_type"]]
    cpus = sum(t["max_workers"] * t["resources"]["CPU"] for t in workers)
    assert cpus >= _paper_trials()  # every trial at once (1 CPU each)
    assert sum(t["max_workers"] for t in workers) <= aws["max_workers"]
    assert "~/.ray/auth_token" in aws["file_mounts"]  # the same token on every node
    assert any("--dashboard-host=127.0.0.1" in c for c in aws["head_start_ray_commands"])
    assert any("pip install -q -e ~/rayso" in c for c in aws["setup_commands"])


def test_rayjob_has_the_fields_kuberay_requires(rayjob):
    assert rayjob["apiVersion"] == "ray.io/v1" and rayjob["kind"] == "RayJob"
    assert rayjob["metadata"]["name"]
    spec = rayjob["spec"]
    assert isinstance(spec["entrypoint"], str) and spec["entrypoint"].strip()
    cluster = spec["rayClusterSpec"]
    head = cluster["headGroupSpec"]
    groups = cluster["workerGroupSpecs"]
    assert isinstance(head["rayStartParams"], dict) and groups
    for template in [head["template"]] + [g["template"] for g in groups]:
        containers = template["spec"]["containers"]
        assert containers and all(c["name"] and c["image"] for c in containers)
        mounts = {m["name"] for c in containers for m in c.get("volumeMounts", [])}
        assert mounts <= {v["name"] for v in template["spec"].get("volumes", [])}
    for g in groups:
        assert g["groupName"] and g["minReplicas"] <= g["replicas"] <= g["maxReplicas"]
    # rayStartParams are strings in KubeRay's CRD.
    for params in [head["rayStartParams"]] + [g["rayStartParams"] for g in groups]:
        assert all(isinstance(v, str) for v in params.values()), params


def test_rayjob_runs_the_paper_sweep_on_s3_and_is_sized_for_it(rayjob):
    args = _sweep_args(rayjob["spec"]["entrypoint"])
    assert args.command == "sweep" and args.profile == "paper"
    assert args.storage_path.startswith(("s3://", "gs://"))
    assert _all_at_once(args)  # the paper profile's limit (sized for 2 cores) is lifted
    cluster = rayjob["spec"]["rayClusterSpec"]
    assert cluster["headGroupSpec"]["rayStartParams"]["num-cpus"] == "0"
    cpus = 0
    for g in cluster["workerGroupSpecs"]:
        per_pod = int(g["rayStartParams"]["num-cpus"])
        (container,) = g["template"]["spec"]["containers"]
        assert int(container["resources"]["requests"]["cpu"]) >= per_pod  # the pod holds its CPUs
        cpus += g["maxReplicas"] * per_pod
    assert cpus >= _paper_trials()


def test_launcher_commands_in_the_recipe_parse(aws):
    """The `ray exec` lines documented at the top of aws.yaml (the paper study, the N = 12 study
    and the scaling design at N = 24) run sweeps rayso accepts, each with every trial at once on
    the cluster's CPUs."""
    text = (CLUSTER / "aws.yaml").read_text()
    lines = [l for l in text.splitlines() if "rayso sweep" in l]
    runs = {a.profile: a for a in (_sweep_args(l.strip("# '").replace("'", "")) for l in lines)}
    assert set(runs) == {"paper", "quick_n12", "quick_n24_relational"}
    workers = [t for name, t in aws["available_node_types"].items() if name != aws["head_node_type"]]
    cpus = sum(t["max_workers"] * t["resources"]["CPU"] for t in workers)
    for args in runs.values():
        assert args.storage_path.startswith("s3://") and _all_at_once(args)
        assert cpus >= _tune_trials(args)
    for profile, n in (("quick_n12", 12), ("quick_n24_relational", 24)):
        assert runs[profile].bundle_size == 1 and _tune_trials(runs[profile]) == 11  # one CPU per setting
        assert plan(profile).tier1_config().env.num_agents == n


def test_max_concurrent_trials_flag(capsys, monkeypatch):
    for var in ("RAY_AIR_NEW_OUTPUT", "TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S"):
        monkeypatch.setenv(var, "")  # recorded, so main()'s setdefault is undone afterwards
        monkeypatch.delenv(var)
    p = plan("paper")
    assert with_concurrency(p, None) == p
    assert with_concurrency(p, 0).config.tune.max_concurrent_trials is None
    assert with_concurrency(p, 5).config.tune.max_concurrent_trials == 5
    assert with_concurrency(p, 5).experiment_name("costs") == p.experiment_name("costs")  # resumes
    assert cli(["sweep", "--profile", "paper", "--max-concurrent-trials", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "rayso sweep: error: `--max-concurrent-trials` = -1 must be >= 0 (0: as many as the cluster's CPUs allow)"
    ]


def test_bundle_size_flag(capsys):
    p = plan("paper")
    assert with_bundle_size(p, None) == p
    one = with_bundle_size(p, 1)
    assert one.config.tune.bundle_size == 1 and p.config.tune.bundle_size > 1
    assert one.experiment_name("costs") != p.experiment_name("costs")  # other Tune trials: a new experiment
    assert cli(["sweep", "--profile", "paper", "--bundle-size", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["rayso sweep: error: `--bundle-size` = 0 must be >= 1 (1: one setting per trial)"]
