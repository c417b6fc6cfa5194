"""A Tier I folder of scripted workers (``tier1.mode: coordinated``): nothing trains, the folder
names the script, and everything that reads a Tier I folder gets the script back."""

import dataclasses
import json

import numpy as np
import pytest

from rayso.common.config import build
from rayso.common.schema import WORKERS_MANIFEST
from rayso.env.policies import masked_coordination_actions
from rayso.env.vector import SoSVectorEnv
from rayso.tier1.config import Tier1Config, Tier1RunSettings
from rayso.tier1.resource_value import TIER1_EVAL
from rayso.tier1.scripted import CoordinatedWorkers, scripted_workers
from rayso.tier1.train import banner, train_draws
from rayso.tier1.workers import export_inference, load_workers


def scripted_config(games: int = 40) -> Tier1Config:
    cfg = Tier1Config.load("quick_n6_coordinated")
    return dataclasses.replace(cfg, eval=dataclasses.replace(cfg.eval, games=games))


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """Two draws' folders of the scripted coordinating workers at N = 6, 40 held-out games."""
    root = tmp_path_factory.mktemp("scripted")
    cfgs = [
        scripted_config(),
        dataclasses.replace(scripted_config(), tier1=dataclasses.replace(scripted_config().tier1, seed=1)),
    ]
    return train_draws(cfgs, [root / "draw0", root / "draw1"])


def test_the_folder_names_its_script_and_holds_no_module(folders):
    manifest = json.loads((folders[0] / WORKERS_MANIFEST).read_text())
    assert manifest["script"] == "coordinated"
    assert manifest["modules"] == {}
    assert manifest["training"]["config"]["tier1"]["mode"] == "coordinated"
    assert isinstance(load_workers(folders[0]), CoordinatedWorkers)


def test_the_workers_act_as_the_script_does(folders):
    workers = load_workers(folders[1])
    env = workers.env
    obs, _ = SoSVectorEnv(env, num_worlds=4).reset(np.arange(4) + 7)
    np.testing.assert_array_equal(workers(obs), masked_coordination_actions(obs, env).astype(np.float32))


def test_its_tier1_table_is_the_coordinated_row_at_no_training(folders):
    report = json.loads((folders[0] / TIER1_EVAL).read_text())
    rows = report["resource_value"]["rows"]
    assert report["games_trained"] == 0 and report["resource_value"]["games"] == 40
    assert rows["learned"]["regret"] == pytest.approx(rows["coordinated"]["regret"], rel=1e-6)  # float32 actions
    assert rows["learned"]["value"]["both"] > 0  # the script uses what it is granted


def test_the_report_names_its_workers_row_by_the_script(folders, tmp_path):
    """The report's Tier I table calls the workers' row by what they are: nothing was learned."""
    from analysis.tier1_section import render, tier1_section

    (tmp_path / "manifest.json").write_text(json.dumps({"workers_checkpoint": str(folders[0])}))
    lines = "\n".join(render(tier1_section(tmp_path))).splitlines()
    rows = [line.split(" | ")[0] for line in lines if line.startswith("| ")]
    assert rows[1:4:2] == ["| scripted (coordinated)", "| coordinated"], rows
    assert "| learned" not in rows


def test_the_inference_export_keeps_the_script(folders, tmp_path):
    export_inference(folders[0], tmp_path / "published")
    manifest = json.loads((tmp_path / "published" / WORKERS_MANIFEST).read_text())
    assert manifest["script"] == "coordinated" and manifest["modules"] == {}
    assert isinstance(load_workers(tmp_path / "published"), CoordinatedWorkers)


def test_an_unknown_script_is_refused_by_name():
    cfg = Tier1Config.load("quick_n6_coordinated")
    with pytest.raises(ValueError, match="mode"):
        build(Tier1RunSettings, {"mode": "scripted"})
    with pytest.raises(ValueError, match="unknown scripted workers `scripted`"):
        scripted_workers("scripted", cfg.env)


def test_the_banner_says_nothing_trains():
    line = banner("quick_n6_coordinated", Tier1Config.load("quick_n6_coordinated"))
    assert line == "Tier I (quick_n6_coordinated): 6 scripted `coordinated` workers, nothing to train"


def test_a_folder_naming_an_unknown_script_is_refused_naming_the_folder(folders, tmp_path):
    manifest = json.loads((folders[0] / WORKERS_MANIFEST).read_text())
    (tmp_path / WORKERS_MANIFEST).write_text(json.dumps({**manifest, "script": "oracle"}))
    with pytest.raises(ValueError, match=f"`{tmp_path}`: unknown scripted workers `oracle`"):
        load_workers(tmp_path)
