"""The frontier command end to end on generated tracks, with tiny settings (a few seconds)."""
from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

from torchrl_warmstart.frontier import ANYTIME_FIELDS, CLOSED_LOOP_FIELDS, speedup_at_equal_quality
from torchrl_warmstart.learning.checkpoint import save_checkpoint
from torchrl_warmstart.learning.policy import make_policy

REPO = Path(__file__).resolve().parents[1]
CAPS = [1, 5, 20]
EVALS = [1, 5, 20]


def _rows(path: Path) -> tuple[list[str], list[dict]]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def test_frontier_command_writes_consistent_tables(tmp_path):
    torch.manual_seed(0)
    ckpt = save_checkpoint(tmp_path / "policy.pt",
                           make_policy(25, 25, torch.tensor([1.2, 5.0]), hidden=(16, 16)))
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "torchrl_warmstart.frontier", "warmstart=all",
           f"warmstart.checkpoint={ckpt}", "scenes=[generated_0]", f"caps=[{','.join(map(str, CAPS))}]",
           "max_steps=30", "reference_cap=20", "anytime.scenes=[generated_1]",
           "anytime.states_per_track=3", "anytime.drive_steps=60", "anytime.skip=10",
           f"anytime.evals=[{','.join(map(str, EVALS))}]", "anytime.reference_cap=60",
           "progress_bar=false", f"output_dir={out}", f"hydra.run.dir={tmp_path / 'hydra'}"]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "speed-up at equal quality" in proc.stdout
    # issue 20.4: the last line says where it wrote, and Hydra's record is there too
    assert proc.stdout.strip().splitlines()[-1] == f"output directory: {out.resolve()}"
    assert (out / ".hydra" / "overrides.yaml").is_file()

    result = json.loads((out / "frontier.json").read_text())
    assert result["meta"]["seed"] == 0 and result["meta"]["versions"]["torchrl"]
    methods = ["zeros", "previous", "learned"]
    # closed loop: one row per (method, cap); a solve never exceeds its cap
    header, rows = _rows(out / "frontier_closed_loop.csv")
    assert header == list(CLOSED_LOOP_FIELDS)
    assert sorted((r["method"], int(r["cap"])) for r in rows) == sorted(
        (m, c) for m in methods for c in CAPS)
    for r in result["closed_loop"]:
        assert 1 <= r["n_evals_mean"] <= r["n_evals_max"] <= r["cap"]
        assert r["solve_time_ms_mean"] > r["policy_time_ms_mean"] >= 0
        assert 0 <= r["laps_completed"] <= r["tracks"] == 1
    assert {r["n_evals_max"] for r in result["closed_loop"] if r["cap"] == 1} == {1}
    # open loop: the best cost after k evaluations never rises with k and never beats the
    # reference (the reference includes every start's best at the largest k)
    header, rows = _rows(out / "frontier_anytime.csv")
    assert header == list(ANYTIME_FIELDS)
    assert len(rows) == len(methods) * len(EVALS)
    assert result["anytime_evals"] == EVALS
    for m in methods:
        r = np.asarray(result["anytime_ratios"][m])
        assert r.shape == (3, len(EVALS))
        assert np.all(r >= 1.0 - 1e-9)
        assert np.all(np.diff(r, axis=1) <= 1e-9)
    for r in result["anytime"]:
        assert r["n_evals_max"] <= r["evals"]
    h = result["headline"]
    assert h["baseline"] == "previous" and h["candidate"] == "learned" and h["reference_cap"] == 20
    assert h["speedup"] is None or h["cap"] in CAPS
    assert (out / "frontier.png").read_bytes()[:4] == b"\x89PNG"


def test_speedup_needs_both_laps_and_tracking():
    rows = [{"method": "previous", "cap": 100, "solve_time_ms_mean": 4.0, "xte_abs_mean": 0.03,
             "laps_completed": 3},
            {"method": "learned", "cap": 5, "solve_time_ms_mean": 0.2, "xte_abs_mean": 0.02,
             "laps_completed": 2},    # better tracking but a lap lost
            {"method": "learned", "cap": 10, "solve_time_ms_mean": 0.4, "xte_abs_mean": 0.04,
             "laps_completed": 3},    # every lap but worse tracking
            {"method": "learned", "cap": 25, "solve_time_ms_mean": 0.8, "xte_abs_mean": 0.03,
             "laps_completed": 3}]
    h = speedup_at_equal_quality(rows, "previous", "learned", 100)
    assert h["cap"] == 25 and h["speedup"] == 5.0
    assert speedup_at_equal_quality(rows[:3], "previous", "learned", 100)["speedup"] is None
    assert speedup_at_equal_quality(rows, "previous", "learned", 200)["baseline_ms"] is None


def test_frontier_command_on_navigation_runs_the_sample_ladder(tmp_path):
    """Issue 26.2: env=nav solver=mppi gives one row per (start, K) and the smallest-K headline."""
    from torchrl_warmstart.mppi_frontier import LADDER_FIELDS

    out = tmp_path / "nav"
    cmd = [sys.executable, "-m", "torchrl_warmstart.frontier", "env=nav", "solver=mppi",
           "warmstart=classical", "nav_maps=[straight_0]", "caps=[4,8]", "reference_cap=8",
           "seeds=[0]", "max_steps=4", "solver.device=cpu", "solver.fallback=split",
           "progress_bar=false", f"output_dir={out}", f"hydra.run.dir={tmp_path / 'hydra'}"]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "headline:" in proc.stdout
    # the maps were given as the ladder's own key: no word of the deprecated tracks=
    assert "deprecated" not in proc.stderr + proc.stdout
    header, rows = _rows(out / "frontier_mppi.csv")
    assert header == list(LADDER_FIELDS)
    assert [(r["method"], int(r["K"])) for r in rows] == [("zeros", 4), ("zeros", 8),
                                                          ("previous", 4), ("previous", 8)]
    result = json.loads((out / "frontier_mppi.json").read_text())
    assert all(r["episodes"] == 2 for r in result["table"])  # the map's two spawns
    assert result["headline"]["reference_k"] == 8 and result["headline"]["candidate"] == "learned"


def test_navigation_ladder_takes_scenes_like_every_command():
    """`frontier env=nav scenes=[...]` drives those maps (it used to fall silently to the test
    maps); the config's default track list is not taken for maps."""
    from omegaconf import OmegaConf

    from torchrl_warmstart.frontier import _requested_scenes

    default = list(OmegaConf.load(REPO / "conf" / "frontier.yaml").scenes)
    assert _requested_scenes({"scenes": default}) is None
    assert _requested_scenes({"scenes": None}) is None
    assert _requested_scenes({"scenes": ["straight_0", "curved_2"]}) == ["straight_0", "curved_2"]
