"""The paper's figures: PNGs from small synthetic runs, missing pieces skipped with a warning."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from torchrl_warmstart.problems.navigation.maps import get_map
from torchrl_warmstart.problems.path_tracking.tracks import Track, save_track
from torchrl_warmstart.infra.plotting import read_records
from torchrl_warmstart.problems.navigation import figures as nav_figures
from torchrl_warmstart.problems.navigation import run_figures as nav_run_figures
from torchrl_warmstart.problems.navigation.figures import nav_paths
from torchrl_warmstart.problems.path_tracking import figures as track_figures
from torchrl_warmstart.problems.path_tracking import run_figures as track_run_figures
from torchrl_warmstart.problems.path_tracking.figures import (corner_window, evals_histograms,
                                                              segment_paths, track_overview)
from torchrl_warmstart.report.figures import make_figures, training_curves

from tests.conftest import circle_track

LAP_FIELDS = ("step", "x", "y", "yaw", "v", "xte", "steer", "throttle", "n_evals", "solve_time",
              "policy_time", "early_stop", "plan_xte", "progress")
EP_FIELDS = ("step", "x", "y", "yaw", "v", "steer", "throttle", "hit", "n_hits", "goal_distance",
             "reward", "n_evals", "solve_time", "policy_time", "plan_obstacle_border")


def _png(p) -> bool:
    p = Path(p)
    return p.is_file() and p.stat().st_size > 1000 and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _warned(caplog, *words: str) -> bool:
    return any(r.levelno == logging.WARNING and all(w in r.getMessage() for w in words)
               for r in caplog.records)


def write_lap(path: Path, track: Track, offset: float, seed: int = 0, cap: int = 100,
              steps: int | None = None) -> Path:
    """A lap record along the centerline, ``offset`` metres to its left."""
    rng = np.random.default_rng(seed)
    h = track.seg_heading
    xy = track.xy + offset * np.c_[-np.sin(h), np.cos(h)]
    n = len(xy) if steps is None else steps
    cols = {k: np.zeros(n) for k in LAP_FIELDS}
    cols.update(step=np.arange(n), x=xy[:n, 0], y=xy[:n, 1], yaw=h[:n], xte=np.full(n, offset),
                n_evals=rng.integers(1, cap + 1, n), progress=np.linspace(0, 1, n))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, np.column_stack([cols[k] for k in LAP_FIELDS]), delimiter=",",
               header=",".join(LAP_FIELDS), comments="", fmt="%.6g")
    return path


def write_episode(path: Path, nav_map, dx: float, n_hits: int = 2) -> Path:
    """An episode record from spawn 0 along the map's centerline, ``dx`` metres aside."""
    cl = nav_map.centerline
    t = np.linspace(0, 1, 60)
    s = np.r_[0, np.cumsum(np.hypot(*np.diff(cl, axis=0).T))]
    x = np.interp(t * s[-1], s, cl[:, 0]) + dx
    y = np.interp(t * s[-1], s, cl[:, 1])
    cols = {k: np.zeros(len(t)) for k in EP_FIELDS}
    hit = np.zeros(len(t))
    hit[20:20 + n_hits] = 1
    cols.update(step=np.arange(len(t)), x=x, y=y, hit=hit, n_evals=np.full(len(t), 200))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, np.column_stack([cols[k] for k in EP_FIELDS]), delimiter=",",
               header=",".join(EP_FIELDS), comments="", fmt="%.6g")
    return path


def write_scalars(run: Path, name: str, metrics: dict[str, np.ndarray]) -> None:
    d = run / "logs" / name / "scalars" / "train"
    d.mkdir(parents=True, exist_ok=True)
    for m, v in metrics.items():
        (d / f"{m}.csv").write_text("".join(f"{250 * (i + 1)},{x}\n" for i, x in enumerate(v)))


def write_config(run: Path, env: str, ablation: str, seed: int, exp: str, **env_keys) -> None:
    from omegaconf import OmegaConf

    run.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(OmegaConf.create({"env": {"name": env, **env_keys},
                                     "ablation": {"name": ablation}, "seed": seed,
                                     "exp_name": exp}), run / "config.yaml")


# ----------------------------------------------------------------------------- pieces
def test_read_records_roundtrip(tmp_path, gen_track):
    p = write_lap(tmp_path / "lap.csv", gen_track, 0.2, steps=50)
    rec = read_records(p)
    assert set(LAP_FIELDS) <= set(rec)
    assert len(rec["x"]) == 50
    np.testing.assert_allclose(rec["xte"], 0.2)


def test_corner_window_boxes_the_tightest_corner():
    th = np.linspace(0, 2 * np.pi, 600, endpoint=False)
    r = 30 + 8 * np.cos(2 * th)          # an ellipse-like loop, tightest at th = 0 and pi
    track = Track("peanut", np.c_[r * np.cos(th), 0.6 * r * np.sin(th)], np.ones(600), np.ones(600))
    (xmin, xmax, ymin, ymax), s = corner_window(track, half_size=6.0)
    assert xmax - xmin == pytest.approx(12.0) and ymax - ymin == pytest.approx(12.0)
    # the tips of the long axis are at x = +-38; the box holds one of them, not a flank
    tip = np.array([38.0, 0.0]) if xmax > 0 else np.array([-38.0, 0.0])
    assert xmin <= tip[0] <= xmax and ymin <= tip[1] <= ymax
    assert s == pytest.approx(0.0, abs=1.0) or s == pytest.approx(track.length / 2, abs=1.0)


def test_track_overview_skips_a_missing_track(tmp_path, gen_track, caplog):
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        out = track_overview([gen_track], [circle_track(), "NoSuchTrack"], tmp_path / "t.png",
                             track_dir=tmp_path)
    assert _png(out)
    assert _warned(caplog, "NoSuchTrack")


def test_track_overview_without_any_track_writes_nothing(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        out = track_overview(["NoSuchTrack"], [], tmp_path / "t.png", track_dir=tmp_path)
    assert out is None and not (tmp_path / "t.png").exists()
    assert _warned(caplog, "no track")


def test_segment_paths_writes_png_and_skips_missing_record(tmp_path, gen_track, caplog):
    rows = {"full": write_lap(tmp_path / "a.csv", gen_track, 0.05),
            "zeros": write_lap(tmp_path / "b.csv", gen_track, -0.3, steps=30),
            "no_bc": tmp_path / "missing.csv"}
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        out = segment_paths(rows, gen_track, tmp_path / "seg.png", failed=["zeros"])
    assert _png(out)
    assert _warned(caplog, "no_bc")
    # an explicit window is honoured too
    assert _png(segment_paths({"full": rows["full"]}, gen_track, tmp_path / "seg2.png",
                              window=(-5.0, 5.0, -5.0, 5.0)))


def test_nav_paths_on_a_shipped_map(tmp_path, caplog):
    m = get_map("straight_0")
    paths = {"full": write_episode(tmp_path / "f.csv", m, 0.5),
             "zeros": write_episode(tmp_path / "z.csv", m, -1.0, n_hits=0),
             "previous": tmp_path / "nope.csv"}
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        out = nav_paths("straight_0", paths, tmp_path / "nav.png")
    assert _png(out)
    assert _warned(caplog, "previous")


def test_nav_overview_skips_unknown_map(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        out = nav_figures.nav_overview(["straight_0", "curved_2", "no_such_map"], tmp_path / "m.png")
    assert _png(out)
    assert _warned(caplog, "no_such_map")


def test_training_curves_skip_runs_without_logs(tmp_path, caplog):
    rng = np.random.default_rng(0)
    for abl in ("full", "no_rl"):
        run = tmp_path / abl / "seed0"
        write_config(run, "path_tracking", abl, 0, "toy")
        metrics = {"bc_val_loss": np.exp(-np.arange(10.0)) + 0.01}
        if abl == "full":
            metrics.update(reward=rng.normal(size=8), xte_abs=rng.random(8))
        write_scalars(run, f"toy_{abl}_s0", metrics)
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        out = training_curves([tmp_path / "full" / "seed0", tmp_path / "no_rl" / "seed0",
                               tmp_path / "gone" / "seed0"], tmp_path / "c.png")
    assert _png(out)
    assert _warned(caplog, "gone")
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        assert training_curves([tmp_path / "gone"], tmp_path / "none.png") is None
    assert not (tmp_path / "none.png").exists()


def test_evals_histograms_pool_sources_and_skip_missing(tmp_path, gen_track, caplog):
    a = write_lap(tmp_path / "a.csv", gen_track, 0.0, seed=1, steps=80)
    b = write_lap(tmp_path / "b.csv", gen_track, 0.0, seed=2, steps=40)
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        out = evals_histograms({"full": [a, b], "zeros": np.full(50, 100.0),
                                "previous": tmp_path / "missing.csv"}, tmp_path / "h.png", cap=100)
    assert _png(out)
    assert _warned(caplog, "previous")
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        assert evals_histograms({"x": tmp_path / "missing.csv"}, tmp_path / "h2.png") is None


# ----------------------------------------------------------------------------- make_figures
@pytest.fixture
def toy_runs(tmp_path, gen_track):
    """Two path-tracking runs (full with baselines, no_bc) and one navigation run."""
    tdir = tmp_path / "tracks"
    save_track(gen_track, tdir / "toy_centerline.csv")
    track = Track("toy", gen_track.xy, gen_track.w_right, gen_track.w_left)
    runs = tmp_path / "runs"
    env = dict(track_dir=str(tdir), train_tracks=["toy"], test_tracks=["NoSuchTrack"])
    full, no_bc = runs / "toy" / "full" / "seed0", runs / "toy" / "no_bc" / "seed0"
    write_config(full, "path_tracking", "full", 0, "toy", **env)
    write_config(no_bc, "path_tracking", "no_bc", 0, "toy", **env)
    laps = full / "eval" / "laps" / "toy"
    write_lap(laps / "learned_cap50_seed0.csv", track, 0.02, cap=50)
    write_lap(laps / "zeros_cap50_seed0.csv", track, -0.4, cap=50, steps=40)
    write_lap(laps / "previous_cap50_seed0.csv", track, 0.1, cap=50)
    write_lap(no_bc / "eval" / "laps" / "toy" / "learned_cap50_seed0.csv", track, -0.05, cap=50)
    for run, abl in ((full, "full"), (no_bc, "no_bc")):
        write_scalars(run, f"toy_{abl}_s0", {"reward": np.linspace(-2, -1, 6),
                                             "bc_val_loss": np.linspace(1, 0.1, 6)})
    nav = runs / "navtoy" / "full" / "seed0"
    write_config(nav, "navigation", "full", 0, "navtoy", train_maps=["straight_0"], test_maps=[])
    m = get_map("straight_0")
    for meth, dx in (("learned", 0.5), ("zeros", -1.0)):
        write_episode(nav / "eval" / "episodes" / "straight_0" / f"{meth}_cap200_spawn0_seed0.csv",
                      m, dx)
    write_episode(nav / "eval" / "episodes" / "straight_0" / "learned_cap200_spawn1_seed0.csv", m,
                  2.0)
    write_scalars(nav, "navtoy_full_s0", {"hit_rate": np.linspace(0.3, 0.0, 5)})
    return {"full": full, "no_bc": no_bc, "nav": nav, "missing": runs / "toy" / "no_rl" / "seed0"}


def test_make_figures_writes_every_figure(tmp_path, toy_runs, caplog):
    out_dir = tmp_path / "figs"
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        written = make_figures(list(toy_runs.values()), out_dir, segment_track="toy")
    names = {p.name for p in written}
    assert names == {"tracks_overview.png", "toy_segment_cap50.png", "evals_hist_cap50.png",
                     "training_curves_toy.png", "nav_straight_0.png", "nav_maps_overview.png",
                     "training_curves_navtoy.png"}
    assert all(_png(p) and p.parent == out_dir for p in written)
    assert _warned(caplog, "no_rl")          # the missing run
    assert _warned(caplog, "NoSuchTrack")    # the missing test track


def test_make_figures_names_methods_after_ablations(tmp_path, toy_runs, monkeypatch):
    seen: dict[str, dict] = {}

    def spy(module, name, index):  # index: position of the {method: records} argument
        real = getattr(module, name)

        def wrapped(*args, **kwargs):
            seen[name] = dict(args[index])
            return real(*args, **kwargs)

        monkeypatch.setattr(module, name, wrapped)  # where the problem's run figures look it up

    for module, name, index in ((track_run_figures, "segment_paths", 0),
                                (track_run_figures, "evals_histograms", 0),
                                (nav_run_figures, "nav_paths", 1)):
        spy(module, name, index)
    make_figures([toy_runs["full"], toy_runs["no_bc"], toy_runs["nav"]], tmp_path / "figs",
                 segment_track="toy")
    assert set(seen["segment_paths"]) == {"full", "no_bc", "zeros", "previous"}
    assert set(seen["evals_histograms"]) == {"full", "no_bc", "zeros", "previous"}
    assert set(seen["nav_paths"]) == {"full", "zeros"}
    # the learned records of each run went to that run's ablation
    assert Path(seen["segment_paths"]["no_bc"]).is_relative_to(toy_runs["no_bc"])
    assert Path(seen["segment_paths"]["full"]).name == "learned_cap50_seed0.csv"
    assert Path(seen["nav_paths"]["full"]).name == "learned_cap200_spawn0_seed0.csv"


def test_make_figures_marks_failed_laps_from_summary(tmp_path, toy_runs, monkeypatch):
    import json

    (toy_runs["full"] / "eval" / "summary.json").write_text(json.dumps({"runs": [
        {"track": "toy", "method": "zeros", "cap": 50, "seed": 0, "lap_completed": False},
        {"track": "toy", "method": "learned", "cap": 50, "seed": 0, "lap_completed": True}]}))
    got = {}
    real = track_figures.segment_paths

    def wrapped(rows, track, path, **kw):
        got.update(kw)
        return real(rows, track, path, **kw)

    monkeypatch.setattr(track_run_figures, "segment_paths", wrapped)
    make_figures([toy_runs["full"]], tmp_path / "figs", segment_track="toy")
    assert list(got["failed"]) == ["zeros"]


def test_make_figures_with_nothing_usable_returns_empty(tmp_path, caplog):
    (tmp_path / "empty_run").mkdir()
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        assert make_figures([tmp_path / "empty_run", tmp_path / "absent"], tmp_path / "figs") == []
    assert _warned(caplog, "empty_run")


def test_corner_window_can_be_limited_to_the_driven_part():
    th = np.linspace(np.pi / 2, np.pi / 2 + 2 * np.pi, 400, endpoint=False)
    t = Track("oval", np.c_[20 * np.cos(th), 8 * np.sin(th)], np.ones(400), np.ones(400))
    (xmin, xmax, _, _), s_c = corner_window(t, half_size=5.0)
    assert xmin < -20 < xmax or xmin < 20 < xmax  # one of the two tight ends
    (_, _, _, _), s_half = corner_window(t, half_size=5.0, s_max=t.length / 2)
    assert abs(s_half - t.length / 4) < 2.0  # the first end, at x = -20
    (_, _, _, _), s_early = corner_window(t, half_size=5.0, s_max=t.length / 8)
    assert s_early <= t.length / 8 + 1e-6
