"""Issue 21: nothing lost or mislabelled (cases 1, 4, 13 for export) and inputs whose
geometry no vehicle drives are refused at load time (case 10); issue 20.5: the export
check passes where the export is right (the shipped policies) and fails where it is not."""
from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.export import main as export_main
from torchrl_warmstart.learning.checkpoint import load_checkpoint, save_checkpoint
from torchrl_warmstart.learning.policy import make_policy

REPO = Path(__file__).resolve().parents[1]
HAVE_ONNX = all(importlib.util.find_spec(m) is not None
                for m in ("onnx", "onnxscript", "onnxruntime"))
FORMATS = ["torchscript", pytest.param("onnx", marks=pytest.mark.skipif(
    not HAVE_ONNX, reason="pip install -e .[export]"))]


def _ckpt(tmp_path, name="policy.pt"):
    return save_checkpoint(tmp_path / name, make_policy(25, 25, torch.tensor([1.2, 5.0]),
                                                        hidden=(8,)))


# ----------------------------------------------------------------------------- export (1, 13)
def test_export_onto_its_own_checkpoint_is_refused(tmp_path, capsys):
    ckpt = _ckpt(tmp_path)
    before = ckpt.read_bytes()
    for out in (str(ckpt), str(tmp_path / "." / "policy.pt")):
        assert export_main([str(ckpt), "--format", "torchscript", "--out", out, "--check"]) == 2
        assert "is the checkpoint itself" in capsys.readouterr().err
    assert ckpt.read_bytes() == before
    load_checkpoint(ckpt)  # still a checkpoint


def test_export_replaces_an_existing_file_only_with_force(tmp_path, capsys):
    ckpt = _ckpt(tmp_path)
    out = tmp_path / "p.ts"
    out.write_text("someone's file")
    assert export_main([str(ckpt), "--format", "torchscript", "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err and out.read_text() == "someone's file"
    assert export_main([str(ckpt), "--format", "torchscript", "--out", str(out), "--force"]) == 0
    assert out.stat().st_size > 100
    assert capsys.readouterr().out.strip().splitlines()[-1] == f"output: {out.resolve()}"


@pytest.mark.parametrize("where", ["under_a_file", "onto_a_directory", "read_only"])
def test_export_to_a_bad_location_is_one_error_line(tmp_path, capsys, where, monkeypatch):
    ckpt = _ckpt(tmp_path)
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    out = {"under_a_file": blocker / "p.ts", "onto_a_directory": tmp_path,
           "read_only": tmp_path / "ro" / "p.ts"}[where]
    if where == "read_only":  # tests run as root, where chmod does not bite: the probe is os.access
        (tmp_path / "ro").mkdir()
        real = __import__("os").access
        monkeypatch.setattr("os.access", lambda p, m: False if Path(p) == tmp_path / "ro"
                            else real(p, m))
    assert export_main([str(ckpt), "--format", "torchscript", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "--out" in err


# ----------------------------------------------------------------------------- export check (20.5)
@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("name", ["f1_cobyla", "nav_mppi"])
def test_shipped_policies_export_and_pass_the_check(name, fmt, tmp_path, capsys):
    out = tmp_path / f"{name}.{fmt}"
    assert export_main([f"pretrained:{name}", "--format", fmt, "--out", str(out), "--check"]) == 0
    text = capsys.readouterr().out
    assert "(ok:" in text and "atol 0.0001 + rtol 0.0001" in text


@pytest.mark.parametrize("fmt", FORMATS)
def test_the_check_still_catches_a_wrong_export(fmt, tmp_path):
    from torchrl_warmstart.export import export_check, export_policy
    from torchrl_warmstart.learning.checkpoint import load_policy

    policy = load_policy("pretrained:f1_cobyla")
    f = export_policy(policy, tmp_path / f"p.{fmt}", fmt)
    assert export_check(f, policy, fmt)["ok"]
    wrong = load_policy("pretrained:f1_cobyla")
    with torch.no_grad():  # a normalizer off by 1 % of a std: what a folding bug looks like
        wrong.module.normalizer.mean.add_(0.01 * wrong.module.normalizer.std)
    res = export_check(f, wrong, fmt)
    assert not res["ok"] and res["worst_fraction"] > 1.0


# ----------------------------------------------------------------------------- publish (4)
@pytest.fixture
def finished_run(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    _ckpt(run)
    (run / "meta.json").write_text(json.dumps({"seed": 0}))
    return run


def test_publish_refuses_an_existing_name_without_force(finished_run, tmp_path):
    from torchrl_warmstart.learning.pretrained import POLICY_FILE, publish_pretrained

    root = tmp_path / "policies"
    publish_pretrained(finished_run, "mine", root=root)
    first = (root / "mine" / POLICY_FILE).read_bytes()
    other = _ckpt(tmp_path, "other.pt")
    shutil.copyfile(other, finished_run / POLICY_FILE)
    with pytest.raises(ConfigError, match=r"pretrained:mine already exists.*--force"):
        publish_pretrained(finished_run, "mine", root=root)
    assert (root / "mine" / POLICY_FILE).read_bytes() == first
    publish_pretrained(finished_run, "mine", root=root, force=True)
    assert (root / "mine" / POLICY_FILE).read_bytes() == other.read_bytes()


@pytest.mark.parametrize("name", ["../escaped", "", "a/b", ".", "f1 cobyla", "/abs"])
def test_publish_refuses_a_name_that_is_not_an_identifier(finished_run, tmp_path, name):
    from torchrl_warmstart.learning.pretrained import publish_pretrained

    root = tmp_path / "policies"
    root.mkdir()
    with pytest.raises(ConfigError, match="not a plain identifier"):
        publish_pretrained(finished_run, name, root=root)
    assert not (tmp_path / "escaped").exists() and list(root.iterdir()) == []


def test_publish_command_refuses_the_shipped_name(finished_run, capsys):
    from torchrl_warmstart.learning.pretrained import main, pretrained_dir

    shipped = (pretrained_dir() / "f1_cobyla" / "policy.pt").read_bytes()
    assert main(["publish", str(finished_run), "f1_cobyla"]) == 2
    assert "already exists" in capsys.readouterr().err
    assert (pretrained_dir() / "f1_cobyla" / "policy.pt").read_bytes() == shipped


# ----------------------------------------------------------------------------- tracks (10)
def _circle_csv(path, radius=30.0, n=400, width=1.1, scale=1.0):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rows = [f"{float(scale * radius * np.cos(a))!r}, {float(scale * radius * np.sin(a))!r}, "
            f"{width!r}, {width!r}"
            for a in th]
    path.write_text("# x_m, y_m, w_tr_right_m, w_tr_left_m\n" + "\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize("kw, match", [
    ({"scale": 1e150}, r"coordinates reach 3e\+151 m"),
    ({"radius": 3.8e7, "n": 400}, r"coordinates reach 3\.8e\+07 m"),  # ~600 km spacing
    ({"radius": 5e4, "n": 10}, r"waypoints are 3\.09e\+04 m apart"),
    ({"radius": 1e-3, "n": 10}, r"waypoints are 0\.000618 m apart"),  # a 2 mm circle
    ({"radius": 1.0, "n": 60}, r"the lap is 6\.28 m long"),
    ({"width": 1e-9}, r"border distances right=1e-09 m"),
])
def test_tracks_no_vehicle_drives_are_refused_naming_the_file(tmp_path, kw, match):
    from torchrl_warmstart.problems.path_tracking.tracks.io import TrackFormatError, load_track

    f = _circle_csv(tmp_path / "bad_centerline.csv", **kw)
    with pytest.raises(TrackFormatError, match=match) as info:
        load_track(f)
    assert str(f) in str(info.value)


def test_a_sane_circle_still_loads(tmp_path):
    from torchrl_warmstart.problems.path_tracking.tracks.io import load_track

    assert load_track(_circle_csv(tmp_path / "ok_centerline.csv")).length > 180


# ----------------------------------------------------------------------------- maps (10)
def _map_dict(name="straight_0"):
    from torchrl_warmstart.problems.navigation.maps.io import get_map, map_to_dict

    return map_to_dict(get_map(name))


def _write(tmp_path, d):
    f = tmp_path / "m.json"
    f.write_text(json.dumps(d))
    return f


def test_a_wall_across_the_road_is_refused(tmp_path):
    from torchrl_warmstart.problems.navigation.maps.io import MapFormatError, load_map

    d = _map_dict()
    hw = d["road"]["half_width"]
    y = 0.5 * (d["spawns"][0][1] + d["goal"]["center"][1])
    d["obstacles"].append([[-hw - 1, y], [hw + 1, y], [hw + 1, y + 0.5], [-hw - 1, y + 0.5],
                           [-hw - 1, y]])
    with pytest.raises(MapFormatError, match=r"m\.json: no path for the vehicle disc"):
        load_map(_write(tmp_path, d))


def test_a_spawn_whose_vehicle_disc_touches_an_obstacle_is_refused(tmp_path):
    from torchrl_warmstart.problems.navigation.maps.io import MapFormatError, load_map

    d = _map_dict()
    x, y, _ = d["spawns"][0]
    d["obstacles"].append([[x + 0.6, y - 0.3], [x + 1.5, y - 0.3], [x + 1.5, y + 0.3],
                           [x + 0.6, y + 0.3], [x + 0.6, y - 0.3]])  # centre clear, disc not
    with pytest.raises(MapFormatError, match=r"vehicle disc .* spawn 0 .* overlaps obstacle"):
        load_map(_write(tmp_path, d))


def test_a_goal_disc_covering_a_spawn_is_refused(tmp_path):
    from torchrl_warmstart.problems.navigation.maps.io import MapFormatError, load_map

    d = _map_dict()
    d["goal"]["radius"] = float(np.hypot(*(np.array(d["spawns"][0][:2])
                                           - np.array(d["goal"]["center"])))) + 1.0
    with pytest.raises(MapFormatError, match=r"spawn 0 .* inside the goal disc"):
        load_map(_write(tmp_path, d))


def test_every_shipped_map_passes_the_disc_checks():
    from torchrl_warmstart.problems.navigation.maps.io import check_map_for_vehicle, get_map, list_maps

    for name in list_maps():
        check_map_for_vehicle(get_map(name), 1.0, name)
