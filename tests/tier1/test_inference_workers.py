"""Inference-only workers: exported from a Tier I checkpoint, they act exactly as it does; a
truncated, altered, foreign or unlisted file is refused with one line naming it."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from support.sweep import make_tiny_workers

from rayso.cli import main as cli
from rayso.tier1.workers import MANIFEST, export_inference, load_workers


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("published")
    src = make_tiny_workers(root / "tier1", seed=3)
    manifest = json.loads((src / MANIFEST).read_text())
    manifest["training"] = {"config": {"tier1": {"games": 1}}, "fingerprint": "abc"}
    (src / MANIFEST).write_text(json.dumps(manifest))
    export_inference(src, root / "workers")
    return src, root / "workers"


def test_exported_actors_act_as_the_checkpoint_and_keep_its_record(exported):
    src, out = exported
    a, b = load_workers(src), load_workers(out)
    obs = np.random.default_rng(0).normal(size=(64, a.env.num_agents, a.env.obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(a(obs), b(obs))
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["format"] == "inference" and manifest["training"]["fingerprint"] == "abc"
    assert sum(f.stat().st_size for f in out.rglob("*") if f.is_file()) < 3 * 2**20
    assert not any(p.suffix == ".pt" for p in out.rglob("*"))  # actors only: no critics, no optimizer


def _broken(exported, tmp_path, how):
    _, out = exported
    bad = tmp_path / "workers"
    shutil.copytree(out, bad)
    actor = bad / "actors" / "worker_0.npz"
    if how == "truncated":
        actor.write_bytes(actor.read_bytes()[:100])
    elif how == "altered":
        data = bytearray(actor.read_bytes())
        data[-40] ^= 0xFF
        actor.write_bytes(bytes(data))
    elif how == "foreign":
        shutil.copy(bad / "actors" / "worker_1.npz", actor)
    elif how == "unlisted":
        shutil.copy(actor, bad / "actors" / "worker_9.npz")
    elif how == "wrong shape":  # a re-hashed actor of another size: the checksum passes, the shape not
        np.savez(actor, w0=np.zeros((3, 3), np.float32), b0=np.zeros(3, np.float32))
        manifest = json.loads((bad / MANIFEST).read_text())
        import hashlib

        manifest["modules"]["worker_0"]["sha256"] = hashlib.sha256(actor.read_bytes()).hexdigest()
        (bad / MANIFEST).write_text(json.dumps(manifest))
    return bad


@pytest.mark.parametrize(
    "how, needle",
    [
        ("truncated", "`actors/worker_0.npz` does not match its checksum"),
        ("altered", "`actors/worker_0.npz` does not match its checksum"),
        ("foreign", "`actors/worker_0.npz` does not match its checksum"),
        ("unlisted", "`actors/worker_9.npz` is not listed in workers.json"),
        ("wrong shape", "`actors/worker_0.npz` does not fit env"),
    ],
)
def test_a_bad_file_is_refused_naming_it(exported, tmp_path, capsys, how, needle):
    bad = _broken(exported, tmp_path, how)
    with pytest.raises(ValueError, match=needle.replace("(", r"\(")):
        load_workers(bad)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    rc = cli(["evaluate", "--profile", "quick", "--workers", str(bad), "--managers", "always_none", "--games", "4"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and needle in err[0], err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before
