"""The verdict after a run (report/verdict.py): the table, summary.md and overview.png."""
from __future__ import annotations

import math

import numpy as np

from torchrl_warmstart.config import load_group
from torchrl_warmstart.problems import get_problem_class, make_problem
from torchrl_warmstart.report.verdict import (MIN_PAIRS, budget_label, verdict_tables,
                                              write_verdict)

PT = get_problem_class("path_tracking").report_spec()
NAV = get_problem_class("navigation").report_spec()


def _rows(evals: dict[str, float], n_tracks: int, seeds=(0, 1), fail=(), cap=100):
    rng = np.random.default_rng(0)
    rows = []
    for t in range(n_tracks):
        for s in seeds:
            for m, e in evals.items():
                rows.append({"scene": f"T{t}", "method": m, "cap": cap, "seed": s,
                             "lap_completed": (m, t) not in fail,
                             "n_evals_mean": e + rng.normal(0, 1.0),
                             "solve_time_ms_mean": e / 100, "policy_time_ms_mean": 0.1,
                             "xte_abs_mean": 0.03})
    return rows


def test_a_clear_win_gets_ratios_p_values_and_a_verdict_that_says_so():
    rows = _rows({"zeros": 80.0, "previous": 60.0, "learned": 50.0}, n_tracks=4)
    (t,) = verdict_tables(rows, PT, {"train": [], "zero-shot": [f"T{i}" for i in range(4)]})
    assert t["split"] == "zero-shot" and t["ours"] == "learned"
    assert t["methods"]["learned"]["done"] == 8 and t["methods"]["learned"]["episodes"] == 8
    r = t["ratios"]["previous"]["effort"]
    assert r["n"] == 8 >= MIN_PAIRS and abs(r["ratio"] - 50 / 60) < 0.02 and r["p"] < 0.05
    assert t["verdict"].startswith("learned needs fewer evaluations than previous (0.8")
    assert "and zeros (0.6" in t["verdict"] and "no test" not in t["verdict"]


def test_losing_laps_significantly_is_named_before_any_effort_saving():
    rows = _rows({"previous": 60.0, "learned": 50.0}, n_tracks=8, seeds=(0,),
                 fail={("learned", t) for t in range(7)})
    (t,) = verdict_tables(rows, PT, {"train": [f"T{i}" for i in range(8)], "zero-shot": []})
    assert t["verdict"].startswith("learned completes fewer laps than previous (1/8 vs 8/8, p = ")
    assert "; though evaluations: 0.8" in t["verdict"]  # the saving is named, after the laps
    assert "needs fewer" not in t["verdict"]


def test_fewer_laps_that_are_not_significant_keep_an_effort_saving_from_reading_as_a_win():
    rows = _rows({"previous": 60.0, "learned": 50.0}, n_tracks=3, fail={("learned", 0)})
    (t,) = verdict_tables(rows, PT, {"train": ["T0", "T1", "T2"], "zero-shot": []})
    assert t["verdict"].startswith("learned completes fewer laps, not significantly, than "
                                   "previous (4/6 vs 6/6, p = 0.500; though evaluations: 0.8")
    assert "needs fewer" not in t["verdict"]


def test_at_cap_1_completing_every_lap_beats_completing_none():
    rows = _rows({"zeros": 1.0, "previous": 1.0, "learned": 1.0}, n_tracks=13, seeds=(0,),
                 fail={(m, t) for m in ("zeros", "previous") for t in range(13)}, cap=1)
    for r in rows:
        r["n_evals_mean"] = 1.0  # the cap: every solve takes its one evaluation
    (t,) = verdict_tables(rows, PT, {"train": [], "zero-shot": [f"T{i}" for i in range(13)]})
    assert t["verdict"] == ("learned completes more laps than previous (13/13 vs 0/13, "
                            "p = 2e-04) and zeros (13/13 vs 0/13, p = 2e-04)")


def test_a_small_saving_that_is_not_significant_is_not_called_fewer():
    rows = _rows({"previous": 60.0, "learned": 59.1}, n_tracks=4)  # 0.985x, noise sd 1
    (t,) = verdict_tables(rows, PT, {"train": [], "zero-shot": [f"T{i}" for i in range(4)]})
    r = t["ratios"]["previous"]["effort"]
    assert r["n"] == 8 and r["p"] >= 0.05 and 0.97 < r["ratio"] < 1.0
    assert t["verdict"].startswith("learned shows no significant difference in laps, "
                                   "evaluations, mean |xte| from previous (evaluations: 0.9")
    assert "fewer" not in t["verdict"]


def test_too_few_pairs_give_the_numbers_and_say_once_that_there_is_no_test():
    rows = _rows({"zeros": 80.0, "previous": 60.0, "learned": 59.0}, n_tracks=1, seeds=(0,))
    for r in rows:
        r["n_evals_mean"] = {"zeros": 80.0, "previous": 60.0, "learned": 59.0}[r["method"]]
    (t,) = verdict_tables(rows, PT, {"train": ["T0"], "zero-shot": []})
    assert math.isnan(t["ratios"]["previous"]["effort"]["p"])
    v = t["verdict"]
    assert v.startswith("learned vs previous: 0.98x evaluations") and "learned vs zeros: 0.7" in v
    assert v.endswith("(1 pair: no test; run >= 6 track x seed pairs)") and v.count("no test") == 1
    assert "fewer" not in v and "more" not in v and "1 pairs" not in v


def test_a_lap_cut_by_max_steps_is_a_segment(tmp_path):
    rows = _rows({"previous": 60.0, "learned": 50.0}, n_tracks=1, seeds=(0,))
    for r in rows:
        r.update(lap_completed=False, completed=True, steps=5)
    (t,) = verdict_tables(rows, PT, {"train": ["T0"], "zero-shot": []})
    assert t["done_word"] == "segments" and t["methods"]["learned"]["done"] == 1
    assert "segments" in t["verdict"] or "0.83x" in t["verdict"]
    problem = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))
    md = write_verdict({"runs": rows}, problem, tmp_path, figure=False).read_text()
    assert "| method | segments |" in md and "laps" not in md


def _nav_rows(hits: dict[str, int], steps: dict[str, int], n_maps=6, hit_every=1):
    rows = []
    for i in range(n_maps):
        for spawn in (0, 1):
            for m in steps:
                k = 2 * i + spawn
                rows.append({"scene": f"M{i}", "method": m, "cap": 200, "seed": 0,
                             "spawn": spawn, "goal_reached": True,
                             "steps": steps[m] + (k % 3),
                             "hit_steps": hits[m] + (k % 2 if hits[m] else 0) if k % hit_every == 0 else 0,
                             "steer_std": 0.1, "n_evals_mean": 200.0,
                             "solve_time_ms_mean": 5.0, "policy_time_ms_mean": 0.1})
    return rows


def test_navigation_ranks_hits_before_steps_and_more_hits_are_never_better():
    rows = _nav_rows({"previous": 0, "learned": 4}, {"previous": 135, "learned": 85})
    (t,) = verdict_tables(rows, NAV, {"train": [], "test": [f"M{i}" for i in range(6)]})
    assert t["methods"]["learned"]["hit_free"] == 0 and t["methods"]["previous"]["hit_free"] == 12
    v = t["verdict"]
    assert v.startswith("learned has more hits than previous (hit-free 0/12 vs 12/12, "
                        "hit steps 4.50 vs 0.00 per episode, p = ")
    assert "though steps: 0.6" in v and "fewer steps" not in v


def test_navigation_a_few_more_hits_without_significance_lead_before_fewer_steps():
    """Issue 26.3: a start with more hits is never called better, even when the hits are too
    few to be significant and the steps are significantly fewer: the hits lead."""
    rows = _nav_rows({"previous": 0, "learned": 1}, {"previous": 135, "learned": 85}, hit_every=12)
    (t,) = verdict_tables(rows, NAV, {"train": [], "test": [f"M{i}" for i in range(6)]})
    v = t["verdict"]
    assert v.startswith("learned has more hits, not significantly, than previous (hit-free "
                        "11/12 vs 12/12, hit steps 0.08 vs 0.00 per episode, p = ")
    assert "; though steps: 0.6" in v and "fewer steps" not in v


def test_every_earlier_loss_can_lead_a_verdict_even_more_steps_before_smoother_steering():
    """Each criterion can be the not-significant loss that leads ("needs more steps, not
    significantly, than") before a later significant gain (a smoother steering)."""
    rows = _nav_rows({"previous": 0, "learned": 0}, {"previous": 90, "learned": 90})
    for k, r in enumerate(r for r in rows if r["method"] == "learned"):
        r["steps"] += 1 if k == 0 else 0  # one episode one step longer: not significant
        r["steer_std"] = 0.05 + 0.001 * k  # every episode smoother: significant
    (t,) = verdict_tables(rows, NAV, {"train": [], "test": [f"M{i}" for i in range(6)]})
    assert t["verdict"].startswith("learned needs more steps, not significantly, than previous (")
    assert "; though steering std: 0.5" in t["verdict"]


def test_summary_md_prints_each_verdict_once_and_never_empty_parentheses(tmp_path):
    problem = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))
    rows = _rows({"zeros": 80.0, "previous": 60.0, "learned": 50.0}, n_tracks=2)
    for r, name in zip(rows, [t for t in problem.scene_names("test") for _ in range(6)]):
        r["scene"] = name
    md = write_verdict({"runs": rows}, problem, tmp_path, figure=False).read_text()
    (t,) = verdict_tables(rows, PT, {"train": problem.scene_names("train"),
                                     "zero-shot": problem.scene_names("test")})
    assert md.count(t["verdict"].replace("|", "\\|")) == 1
    assert "()" not in md and "1 pairs" not in md


def test_the_console_table_never_cuts_a_header(caplog, tmp_path):
    from torchrl_warmstart.problems import get_problem_class

    spec = get_problem_class("pendulum").report_spec()
    rows = [{"scene": "long", "method": m, "cap": 64, "seed": s, "swung_up": True,
             "steps": 90 + s, "angle_error_mean": 0.5, "n_evals_mean": 64.0,
             "solve_time_ms_mean": 2.0, "policy_time_ms_mean": 0.1}
            for m in ("previous", "learned") for s in range(2)]
    problem = make_problem(load_group("env", "pendulum"), load_group("solver", "pendulum_mppi"))
    with caplog.at_level("INFO", logger="torchrl_warmstart"):
        write_verdict({"runs": rows}, problem, tmp_path, figure=False)
    assert spec.quality_label == "mean |angle error| (rad)" and spec.quality_label in caplog.text
    assert "()" not in caplog.text


def test_mppi_budgets_are_samples_never_a_cap():
    assert budget_label(NAV, 200) == "200 samples"
    assert budget_label(PT, 100) == "evaluation cap 100"


def test_write_verdict_writes_summary_md_and_the_overview_figure(tmp_path, caplog):
    problem = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))
    rows = _rows({"zeros": 80.0, "previous": 60.0, "learned": 50.0}, n_tracks=2)
    for r, name in zip(rows, [t for t in problem.scene_names("test") for _ in range(6)]):
        r["scene"] = name
    with caplog.at_level("INFO", logger="torchrl_warmstart"):
        path = write_verdict({"runs": rows}, problem, tmp_path)
    md = path.read_text()
    assert md.startswith("# COBYLA path tracking: summary")
    assert "**Verdict (zero-shot, evaluation cap 100):**" in md
    assert "| learned / baseline | pairs | evaluations | ms/step | mean \\|xte\\| (m) |" in md
    assert (tmp_path / "overview.png").stat().st_size > 5_000
    assert "verdict:" in caplog.text and str(path) in caplog.text


def test_an_mppi_summary_shows_samples_and_compares_steps(tmp_path):
    problem = make_problem(load_group("env", "nav"), load_group("solver", "mppi"))
    rows = []
    for i, name in enumerate(problem.scene_names("test")):
        for spawn in (0, 1):
            for m, steps in (("zeros", 130), ("previous", 92), ("learned", 88)):
                rows.append({"scene": name, "method": m, "cap": 200, "seed": 0, "spawn": spawn,
                             "goal_reached": True, "steps": steps + i + spawn,
                             "n_evals_mean": 200.0, "solve_time_ms_mean": 5.0,
                             "policy_time_ms_mean": 0.1, "hit_steps": 0})
    md = write_verdict({"runs": rows}, problem, tmp_path, figure=False).read_text()
    assert "## test, 200 samples" in md and "cap" not in md
    assert ("| method | goals | hit-free | hit steps | samples per step | steps | step ms "
            "| (policy) | steering std |") in md
    assert "learned needs fewer steps than previous" in md


def test_navigation_more_goals_with_more_hits_names_the_hits_beside_the_goals():
    rows = _nav_rows({"previous": 0, "learned": 4}, {"previous": 135, "learned": 85})
    for r in rows:  # previous gets stuck in 10 of 12 episodes, learned never
        if r["method"] == "previous" and (2 * int(r["scene"][1:]) + r["spawn"]) < 10:
            r["goal_reached"] = False
    (t,) = verdict_tables(rows, NAV, {"train": [], "test": [f"M{i}" for i in range(6)]})
    v = t["verdict"]
    assert v.startswith("learned completes more goals than previous (12/12 vs 2/12, p = ")
    assert "; though hit-free 0/12 vs 12/12, hit steps 4.50 vs 0.00 per episode, p = " in v
    assert "better" not in v
