"""Issue 29, items 2 and 4: a scene name is never a file path, and results and caches are
keyed by the scene's content (a name that now means other geometry is said so)."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from torchrl_warmstart.config import load_group
from torchrl_warmstart.infra.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
TRACKS = REPO / "assets" / "tracks"
MAPS = REPO / "assets" / "maps"


def _cfg(env="f1tenth", solver="cobyla", **kw):
    c = {"env": OmegaConf.to_container(load_group("env", env)),
         "solver": OmegaConf.to_container(load_group("solver", solver)),
         "methods": ["zeros"], "caps": [5] if solver == "cobyla" else [8], "seeds": [0],
         "checkpoint": None, "max_steps": 2, "n_jobs": 1, "progress_bar": False}
    c.update(kw)
    return c


def _files(root: Path) -> set[Path]:
    return {p for p in root.rglob("*") if p.is_file()}


# ----------------------------------------------------------------------------- item 2
def test_a_map_named_by_a_relative_path_writes_nothing_outside_output_dir(tmp_path, monkeypatch):
    from torchrl_warmstart.evaluate import evaluate

    (tmp_path / "x").mkdir()
    shutil.copyfile(MAPS / "train" / "straight_0.json", tmp_path / "x" / "good.json")
    cwd = tmp_path / "a" / "b"
    cwd.mkdir(parents=True)
    monkeypatch.chdir(cwd)
    before = _files(tmp_path)
    summary = evaluate(_cfg("nav", "mppi", tracks=["../../x/good.json"]), "out")
    new = _files(tmp_path) - before
    assert new and all(cwd / "out" in p.parents for p in new), sorted(map(str, new))
    assert {r["scene"] for r in summary["runs"]} == {"../../x/good.json"}
    (folder,) = {p.parent for p in new if p.suffix == ".csv"}
    assert folder.parent == cwd / "out" / "episodes" and ".." not in folder.name


def test_a_map_named_by_its_absolute_path_works_end_to_end(tmp_path):
    from torchrl_warmstart.evaluate import evaluate
    from torchrl_warmstart.infra.scene_keys import scene_id

    m = tmp_path / "maps" / "mine.json"
    m.parent.mkdir()
    shutil.copyfile(MAPS / "train" / "straight_0.json", m)
    out = tmp_path / "out"
    summary = evaluate(_cfg("nav", "mppi", tracks=[str(m)]), out)
    assert (out / "summary.json").is_file() and len(summary["runs"]) == 2  # both spawns
    assert sorted(p.name for p in (out / "episodes" / scene_id(str(m))).glob("*.csv")) == [
        "zeros_cap8_spawn0_seed0.csv", "zeros_cap8_spawn1_seed0.csv"]
    evaluate(_cfg("nav", "mppi", tracks=[str(m)]), out)  # and it resumes


def test_a_track_named_by_its_csv_path_works_and_stays_inside(tmp_path, monkeypatch):
    from torchrl_warmstart.evaluate import evaluate

    (tmp_path / "x").mkdir()
    shutil.copyfile(TRACKS / "generated_0_centerline.csv", tmp_path / "x" / "good.csv")
    cwd = tmp_path / "a" / "b"
    cwd.mkdir(parents=True)
    monkeypatch.chdir(cwd)
    before = _files(tmp_path)
    evaluate(_cfg(tracks=["../../x/good.csv"]), "out")
    new = _files(tmp_path) - before
    assert new and all(cwd / "out" in p.parents for p in new), sorted(map(str, new))


def test_scene_ids_are_plain_file_names():
    from torchrl_warmstart.infra.scene_keys import scene_id

    for name in ("../../x/good.json", "/abs/x/good.json", "test/curved_103", "..", ".hidden",
                 "a b/c", "C:\\maps\\m.json"):
        sid = scene_id(name)
        assert "/" not in sid and "\\" not in sid and ".." not in sid and not sid.startswith(".")
    assert scene_id("generated_0") == "generated_0"  # plain names: the old file layout
    assert scene_id("/a/good.json") != scene_id("/b/good.json")


# ----------------------------------------------------------------------------- item 4
def _redefine_generated_0(tmp_path, monkeypatch) -> Path:
    """``generated_0`` now names generated_1's geometry, as a user's track dir would."""
    d = tmp_path / "my_tracks"
    d.mkdir()
    shutil.copyfile(TRACKS / "generated_1_centerline.csv", d / "generated_0_centerline.csv")
    monkeypatch.setenv("TORCHRL_WARMSTART_TRACKS", str(d))
    return d


def test_an_evaluation_is_not_resumed_on_a_redefined_track(tmp_path, monkeypatch):
    from torchrl_warmstart.evaluate import evaluate

    out = tmp_path / "eval"
    evaluate(_cfg(tracks=["generated_0"]), out)
    laps = {f: f.read_bytes() for f in (out / "laps").rglob("*.*")}
    _redefine_generated_0(tmp_path, monkeypatch)
    with pytest.raises(ConfigError, match=r"episodes of 'generated_0' made on other geometry: "
                                          r"the name now means other content.*overwrite=true"):
        evaluate(_cfg(tracks=["generated_0"]), out)
    assert {f: f.read_bytes() for f in (out / "laps").rglob("*.*")} == laps
    evaluate(_cfg(tracks=["generated_0"], overwrite=True), out)  # asked for: re-run


def test_episodes_keyed_by_name_only_are_not_reused(tmp_path):
    """An evaluation of a version before content keys cannot be told from other geometry."""
    import json

    from torchrl_warmstart.evaluate import evaluate

    out = tmp_path / "eval"
    evaluate(_cfg(tracks=["generated_0"]), out)
    for f in (out / "laps").rglob("*.json"):  # what the older version wrote
        rec = json.loads(f.read_text())
        rec.pop("scene_sha256")
        rec["eval_key"] = _base_key()
        f.write_text(json.dumps(rec))
    with pytest.raises(ConfigError, match="keyed by its name only"):
        evaluate(_cfg(tracks=["generated_0"]), out)


def _base_key() -> str:
    """The episode key without the scene's content, as ``evaluate`` computes it (the keys a
    Python dict leaves out filled with the command's defaults)."""
    from torchrl_warmstart.infra.config_checks import EVALUATE_EXTRA_DEFAULTS
    from torchrl_warmstart.infra.config_files import command_defaults
    from torchrl_warmstart.evaluate import _EPISODE_KEYS
    from torchrl_warmstart.infra.run_info import config_hash

    c = {**command_defaults("evaluate"), **EVALUATE_EXTRA_DEFAULTS, **_cfg(tracks=["generated_0"])}
    return config_hash({k: c[k] for k in _EPISODE_KEYS})


def test_expert_data_is_keyed_by_the_scenes_content(tmp_path, monkeypatch):
    from hydra import compose, initialize_config_dir

    from torchrl_warmstart.config import validate_structure
    from torchrl_warmstart.learning.expert import collect_expert_data
    from torchrl_warmstart.problems import make_problem
    from torchrl_warmstart.train import _data_dir

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        c = validate_structure(compose("train", ["+exp=smoke", f"data.dir={tmp_path / 'data'}",
                                                 "env.train_tracks=[generated_0]",
                                                 "expert.max_evals=30"]))

    def problem():
        return make_problem(c["env"], c["solver"], c["expert"])

    first = _data_dir(c, problem())
    collect_expert_data(problem(), ["generated_0"], num_pairs=3, out_dir=first, shard_size=3,
                        seed=0, progress_bar=False)
    _redefine_generated_0(tmp_path, monkeypatch)
    assert _data_dir(c, problem()) != first  # another dataset for the other geometry
    with pytest.raises(ValueError, match=r"expert data of generated_0 collected on other "
                                         r"content \(the name now means other geometry\)"):
        collect_expert_data(problem(), ["generated_0"], num_pairs=3, out_dir=first, shard_size=3,
                            seed=0, progress_bar=False)


def test_a_track_dir_that_does_not_exist_is_an_error(tmp_path, monkeypatch):
    from torchrl_warmstart.problems import make_problem
    from torchrl_warmstart.problems.path_tracking.tracks.registry import (TrackNotFoundError,
                                                                          get_track)

    monkeypatch.setenv("TORCHRL_WARMSTART_TRACKS", str(tmp_path / "typo"))
    with pytest.raises(TrackNotFoundError, match=r"TORCHRL_WARMSTART_TRACKS=.*typo.* is not a "
                                                 r"directory.*unset it"):
        get_track("generated_0")
    monkeypatch.delenv("TORCHRL_WARMSTART_TRACKS")
    env = load_group("env", "f1tenth")
    env.track_dir = str(tmp_path / "typo2")
    p = make_problem(env, load_group("solver", "cobyla"))
    with pytest.raises(FileNotFoundError, match=r"env\.track_dir=.*typo2"):
        p.load_scenes(["generated_0"])


def test_a_map_dir_that_does_not_exist_is_an_error(tmp_path):
    from torchrl_warmstart.problems import make_problem

    env = load_group("env", "nav")
    env.map_dir = str(tmp_path / "typo")
    with pytest.raises(ConfigError, match=r"env\.map_dir=.*typo: not a directory"):
        make_problem(env, load_group("solver", "mppi")).load_scenes(["straight_0"])


def test_episodes_written_with_the_old_track_column_are_still_reused(tmp_path):
    """Rows and episode metas now name the scene ``"scene"``; an evaluation directory written
    by an earlier version (``"track"``) is read, its episodes reused, not re-run."""
    import json

    from torchrl_warmstart.evaluate import evaluate

    out = tmp_path / "out"
    cfg = _cfg(tracks=["generated_0"])
    first = evaluate(cfg, out)
    assert {r["scene"] for r in first["runs"]} == {"generated_0"}
    (row_file,) = (out / "laps").glob("*/*.json")
    saved = json.loads(row_file.read_text())
    for part in ("meta", "row"):  # what a file of the previous version holds
        saved[part] = {("track" if k == "scene" else k): v for k, v in saved[part].items()}
    row_file.write_text(json.dumps(saved))
    csv = row_file.with_suffix(".csv")
    csv.write_text(csv.read_text())  # same content; a re-run would rewrite it
    stamp = csv.stat().st_mtime_ns
    again = evaluate(cfg, out)
    assert csv.stat().st_mtime_ns == stamp  # reused
    assert [r["scene"] for r in again["runs"]] == ["generated_0"]
    assert again["runs"][0]["n_evals_mean"] == first["runs"][0]["n_evals_mean"]
