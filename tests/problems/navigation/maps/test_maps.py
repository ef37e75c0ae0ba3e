from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from torchrl_warmstart.problems.navigation.maps import (MapFormatError, MapNotFoundError, NavMap,
                                                        TEST_MAPS, TRAIN_MAPS, generate_map,
                                                        get_map, list_maps, load_map, map_to_dict,
                                                        maps_dir, path_exists, polygon_problem,
                                                        polygon_sdf, ray_ranges, road_distance,
                                                        road_offset, save_map, vehicle_hits)
from torchrl_warmstart.problems.navigation.maps.__main__ import main as maps_cli
from torchrl_warmstart.problems.navigation.maps.geometry import edge_table, min_polygon_sdf
from torchrl_warmstart.problems.navigation.maps.plot import plot_map



pytestmark = pytest.mark.usefixtures("one_torch_thread")


SQUARE = torch.tensor([[[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]])
STRAIGHT = torch.tensor([[0.0, 0.0], [0.0, 50.0]])


def _demo_map() -> NavMap:
    return NavMap("demo", "straight", np.array([[0.0, 0.0], [0.0, 60.0]]), 4.0,
                  [np.array([[-1.0, 30.0], [1.0, 30.0], [0.0, 32.0]]),
                   np.array([[2.0, 40.0], [3.0, 40.0], [3.0, 41.0], [2.0, 41.0]])],
                  [(-2.0, 5.0, math.pi / 2), (2.0, 5.0, math.pi / 2)], np.array([0.0, 55.0]),
                  2.5)


# --------------------------------------------------------------------------- generator


def test_generator_is_deterministic_and_seeded():
    a, b = generate_map(5, "curved"), generate_map(5, "curved")
    assert np.array_equal(a.centerline, b.centerline)
    assert len(a.obstacles) == len(b.obstacles)
    assert all(np.array_equal(p, q) for p, q in zip(a.obstacles, b.obstacles))
    assert a.spawns == b.spawns and np.array_equal(a.goal_center, b.goal_center)
    c = generate_map(6, "curved")
    assert not np.array_equal(a.centerline[-1], c.centerline[-1])


@pytest.mark.parametrize("kind,seed", [("straight", 7), ("curved", 8), ("curved", 9)])
def test_generated_map_properties(kind, seed):
    m = generate_map(seed, kind)
    assert m.kind == kind and m.name == f"{kind}_{seed}"
    assert 6 <= m.num_obstacles <= 12
    assert 59.0 <= m.length <= 101.0 and m.half_width == 4.0
    if kind == "straight":
        assert np.allclose(m.centerline[:, 0], 0.0) and np.all(np.diff(m.centerline[:, 1]) > 0)
    else:
        assert np.ptp(m.centerline[:, 0]) > 1.0  # it really curves
    for poly in m.obstacles:
        assert polygon_problem(poly) is None and 3 <= len(poly) <= 8
        assert np.hypot(*(poly - poly.mean(0)).T).max() <= 2.5 * 2 + 1e-9
    # a left and a right spawn, side by side, both clear of obstacles, goal near the end
    (xl, yl, hl), (xr, yr, hr) = m.spawns
    left = np.array([-math.sin(hl), math.cos(hl)])
    assert np.dot(np.array([xl - xr, yl - yr]), left) > 0
    t = m.to_tensors(dtype=torch.float64)
    pts = torch.tensor(np.array([[xl, yl], [xr, yr], m.goal_center]))
    assert torch.all(polygon_sdf(pts, t["obstacles"]).amin(-1) > 1.0)
    assert path_exists(m)
    # sizes vary and some obstacles sit near the road centre, some near a border
    lat, _ = road_offset(torch.tensor(np.array([p.mean(0) for p in m.obstacles])), t["centerline"])
    assert lat.abs().min() < 2.0


def test_generator_rejects_unknown_kind():
    with pytest.raises(ValueError, match="unknown map kind"):
        generate_map(0, "spiral")


def test_path_check_detects_a_blocked_road():
    m = _demo_map()
    wall = np.array([[-5.0, 20.0], [5.0, 20.0], [5.0, 21.0], [-5.0, 21.0]])
    blocked = dataclasses.replace(m, obstacles=[wall])
    assert path_exists(m) and not path_exists(blocked)


# --------------------------------------------------------------------------- shipped maps


def test_shipped_splits():
    train, test = list_maps("train"), list_maps("test")
    assert sorted(train) == sorted(f"{k}_{s}" for k, s in TRAIN_MAPS)
    assert sorted(test) == sorted(f"{k}_{s}" for k, s in TEST_MAPS)
    assert sum(n.startswith("straight") for n in train) == 2 and len(train) == 4
    assert sum(n.startswith("straight") for n in test) == 3 and len(test) == 6
    assert not set(train) & set(test)
    assert not {s for _, s in TRAIN_MAPS} & {s for _, s in TEST_MAPS}


@pytest.mark.parametrize("split", ["train", "test"])
def test_shipped_maps_are_valid_and_match_the_generator(split):
    for name in list_maps(split):
        path = maps_dir() / split / f"{name}.json"
        m = load_map(path)  # validates
        assert (maps_dir() / split / f"{name}.png").stat().st_size > 1000
        g = generate_map(m.seed, m.kind)
        assert np.allclose(m.centerline, g.centerline)
        assert len(m.obstacles) == len(g.obstacles)
        assert all(np.allclose(p, q) for p, q in zip(m.obstacles, g.obstacles))
        assert path_exists(m)


def test_get_map_resolves_and_reports_missing():
    assert get_map("curved_103").kind == "curved"
    assert get_map("test/straight_100").name == "straight_100"
    with pytest.raises(MapNotFoundError, match=r"straight_0.*python -m torchrl_warmstart.maps"):
        get_map("nope")
    with pytest.raises(ValueError, match="unknown map split"):
        list_maps("validation")


def test_save_load_round_trip(tmp_path):
    m = _demo_map()
    p = save_map(m, tmp_path / "demo.json")
    back = load_map(p)
    assert back.name == "demo" and back.kind == "straight"
    assert np.allclose(back.centerline, m.centerline)
    assert all(np.allclose(a, b) for a, b in zip(back.obstacles, m.obstacles))
    raw = json.loads(p.read_text())
    assert raw["obstacles"][0][0] == raw["obstacles"][0][-1]  # rings stored closed


def test_to_tensors_pads_by_repeating_the_last_vertex():
    t = _demo_map().to_tensors()
    assert t["obstacles"].shape == (2, 4, 2) and t["obstacles"].dtype == torch.float32
    assert t["obstacle_nverts"].tolist() == [3, 4]
    assert torch.equal(t["obstacles"][0, 3], t["obstacles"][0, 2])
    assert t["centerline"].shape == (2, 2) and t["half_width"].shape == ()
    assert t["goal_center"].shape == (2,) and t["goal_radius"].shape == ()


# --------------------------------------------------------------------------- bad input


def _set(d, keys, value):
    for k in keys[:-1]:
        d = d[k]
    d[keys[-1]] = value


def _ring(*pts):
    return [list(p) for p in pts] + [list(pts[0])]


BAD = [
    ("missing key", lambda d: d.pop("goal"), r"missing key\(s\) \['goal'\]"),
    ("wrong type", lambda d: _set(d, ["road", "half_width"], "wide"),
     r"half_width must be a number"),
    ("negative width", lambda d: _set(d, ["road", "half_width"], -1.0), r"must be positive"),
    ("unknown kind", lambda d: _set(d, ["kind"], "spiral"), r"unknown kind"),
    ("open ring", lambda d: _set(d, ["obstacles", 0], [[-1, 30], [1, 30], [0, 32]]),
     r"obstacle 0 is not closed"),
    ("two vertices", lambda d: _set(d, ["obstacles", 0], _ring((-1, 30), (1, 30), (1, 30))),
     r"obstacle 0 is not a simple polygon: degenerate: 2 distinct"),
    ("collinear", lambda d: _set(d, ["obstacles", 0], _ring((-1, 30), (0, 30), (1, 30))),
     r"obstacle 0 .*zero area"),
    ("self-intersecting",
     lambda d: _set(d, ["obstacles", 1], _ring((2, 40), (3, 41), (3, 40), (2, 41))),
     r"obstacle 1 .*self-intersecting"),
    ("nan", lambda d: _set(d, ["obstacles", 0, 1], [float("nan"), 30.0]), r"NaN or inf"),
    ("inf", lambda d: _set(d, ["road", "centerline", 1], [0.0, float("inf")]), r"NaN or inf"),
    ("bad shape", lambda d: _set(d, ["spawns"], [[1.0, 2.0]]), r"spawns must have shape \(n, 3\)"),
    ("no spawns", lambda d: _set(d, ["spawns"], []), r"no spawns"),
    ("spawn off road", lambda d: _set(d, ["spawns", 0], [-5.0, 5.0, 1.57]),
     r"spawn 0 .* is off the road"),
    ("spawn in obstacle", lambda d: _set(d, ["spawns", 1], [0.0, 30.5, 1.57]),
     r"spawn 1 .* is inside an obstacle"),
    ("goal off road", lambda d: _set(d, ["goal", "center"], [6.0, 55.0]),
     r"goal centre .* off the road"),
    ("goal in obstacle", lambda d: _set(d, ["goal", "center"], [2.5, 40.5]),
     r"goal centre .* inside an obstacle"),
]


@pytest.mark.parametrize("name,mutate,match", BAD, ids=[b[0] for b in BAD])
def test_bad_maps_raise_clear_errors(tmp_path, name, mutate, match):
    d = map_to_dict(_demo_map())
    mutate(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(MapFormatError, match=match) as ei:
        load_map(p)
    assert str(p) in str(ei.value)  # the message names the file


def test_malformed_json_and_missing_file(tmp_path):
    p = tmp_path / "broken.json"
    p.write_text('{"name": "x", "kind": ')
    with pytest.raises(MapFormatError, match=r"broken.json: malformed JSON at line 1"):
        load_map(p)
    with pytest.raises(MapFormatError, match=r"does not exist"):
        load_map(tmp_path / "absent.json")
    p.write_text("[1, 2]")
    with pytest.raises(MapFormatError, match=r"top level must be a JSON object"):
        load_map(p)


# --------------------------------------------------------------------------- geometry


def test_sdf_of_a_square():
    pts = torch.tensor([[1.0, 1.0], [1.0, 0.5], [4.0, 1.0], [3.0, 3.0], [2.0, 1.0], [-1.0, 1.0]])
    sdf = polygon_sdf(pts, SQUARE).squeeze(-1)
    assert sdf.tolist() == pytest.approx([-1.0, -0.5, 2.0, math.sqrt(2), 0.0, 1.0], abs=1e-6)


def test_sdf_nonconvex_batched_and_padded():
    # an L shape: the notch corner (1.5, 1.5) is outside
    ell = torch.tensor([[[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]]])
    pts = torch.tensor([[0.5, 1.5], [1.5, 1.5], [1.5, 0.5]])
    assert polygon_sdf(pts, ell).squeeze(-1).tolist() == pytest.approx([-0.5, 0.5, -0.5])
    padded = torch.cat([SQUARE, SQUARE[:, -1:].expand(1, 2, 2)], 1)  # 6 vertices, 2 repeated
    both = torch.cat([padded, ell], 0)
    grid = torch.rand(3, 4, 2, dtype=torch.float64) * 4 - 1
    out = polygon_sdf(grid, both)
    assert out.shape == (3, 4, 2) and out.dtype == torch.float64
    assert torch.allclose(out[..., 0], polygon_sdf(grid, SQUARE.double())[..., 0])


def test_min_polygon_sdf_matches_per_polygon_for_disjoint_polygons():
    m = generate_map(0)
    t = m.to_tensors()
    pts = torch.stack([torch.rand(2000) * 8 - 4, torch.rand(2000) * m.length], -1)
    ref = polygon_sdf(pts, t["obstacles"]).amin(-1)
    assert torch.allclose(min_polygon_sdf(pts, edge_table(t["obstacles"])), ref, atol=1e-5)


def test_road_offset_projects_onto_segments():
    pts = torch.tensor([[-1.5, 4.0], [2.0, 25.0], [1.0, -3.0], [0.5, 60.0]])
    lat, s = road_offset(pts, STRAIGHT)
    assert lat.tolist() == pytest.approx([1.5, -2.0, -1.0, -0.5], abs=1e-5)  # + = left of +y
    assert s.tolist() == pytest.approx([4.0, 25.0, -3.0, 60.0], abs=1e-4)  # ends extend
    assert road_distance(pts, STRAIGHT).tolist() == pytest.approx([1.5, 2.0, 1.0, 0.5], abs=1e-5)
    # a corner: +y then +x; left of the second segment is +y
    cl = torch.tensor([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0]])
    lat, s = road_offset(torch.tensor([[5.0, 11.0], [-1.0, 5.0], [5.0, 9.0]]), cl)
    assert lat.tolist() == pytest.approx([1.0, 1.0, -1.0], abs=1e-5)
    assert s.tolist() == pytest.approx([15.0, 5.0, 15.0], abs=1e-4)


def test_ray_ranges_against_a_wall():
    wall = torch.tensor([[[-5.0, 10.0], [5.0, 10.0], [5.0, 11.0], [-5.0, 11.0]]])
    pose = torch.tensor([[0.0, 3.0, math.pi / 2], [1.0, 3.0, 0.0]])
    r = ray_ranges(pose, 4, 30.0, wall, None, STRAIGHT, 4.0)
    assert r.shape == (2, 4)
    # ahead (the wall), left and right (the borders), behind (open end cap: max range)
    assert r[0].tolist() == pytest.approx([7.0, 4.0, 30.0, 4.0], abs=1e-4)
    assert r[1].tolist() == pytest.approx([3.0, 7.0, 5.0, 30.0], abs=1e-4)  # facing +x
    fan = ray_ranges(pose[:1], 3, 30.0, wall, None, STRAIGHT, 4.0, fov=math.pi / 2)
    assert fan[0, 1].item() == pytest.approx(7.0, abs=1e-4)
    assert fan[0, 0].item() == pytest.approx(4.0 * math.sqrt(2), abs=1e-3)  # right border first


def test_vehicle_hits():
    pts = torch.tensor([[2.5, 1.0], [3.5, 1.0], [1.0, 1.0], [-2.9, 20.0], [3.2, 20.0]])
    assert vehicle_hits(pts, 1.0, SQUARE).tolist() == [True, False, True, False, False]
    # with the road: a disc of radius 1 leaves the 4 m half-width beyond |lateral| = 3
    on_road = vehicle_hits(pts, 1.0, SQUARE, None, STRAIGHT, 4.0).tolist()
    assert on_road == [True, True, True, False, True]
    assert not vehicle_hits(pts[:1], 1.0, SQUARE[:0]).item()


# --------------------------------------------------------------------------- CLI, plot


def test_cli_list_and_show(capsys, tmp_path):
    assert maps_cli(["list"]) == 0
    out = capsys.readouterr().out
    assert "train straight_0" in out and "test  curved_105" in out
    assert maps_cli(["show", "curved_2", "--png", str(tmp_path / "c.png")]) == 0
    assert "curved road" in capsys.readouterr().out and (tmp_path / "c.png").is_file()
    assert maps_cli(["show", "nope"]) == 1


def test_cli_show_accepts_a_map_file_path(capsys, tmp_path):
    path = save_map(get_map("curved_2"), tmp_path / "mine.json")
    assert maps_cli(["show", str(path)]) == 0
    out = capsys.readouterr().out
    assert "curved road" in out and str(path) in out
    assert maps_cli(["show", str(tmp_path / "missing.json")]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert maps_cli(["show", "bogus/curved_2"]) == 1
    assert "not a map split" in capsys.readouterr().err


def test_plot_map_with_paths(tmp_path):
    drive = np.c_[np.zeros(5), np.arange(5.0)]
    p = plot_map(_demo_map(), tmp_path / "d.png", paths={"drive": drive})
    assert p.stat().st_size > 1000
