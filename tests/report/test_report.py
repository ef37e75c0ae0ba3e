from __future__ import annotations

import json

from torchrl_warmstart.problems.navigation.problem import NavigationProblem
from torchrl_warmstart.problems.path_tracking.problem import PathTrackingProblem
from torchrl_warmstart.report import build_report, collect_rows, compare, main, spec_table


def _run(tmp_path, name, ablation, seed, laps):
    d = tmp_path / name
    (d / "eval").mkdir(parents=True)
    (d / "config.yaml").write_text(f"ablation:\n  name: {ablation}\n")
    # the summary as versions before 2026-12-19 wrote it ("track", read as "scene")
    runs = [{"track": t, "method": m, "cap": 100, "seed": seed, "lap_completed": ok,
             "solve_time_ms_mean": base + seed * 0.1, "n_evals_mean": 10 * base,
             "xte_abs_mean": 0.03} for (t, m, base, ok) in laps]
    (d / "eval" / "summary.json").write_text(json.dumps({"runs": runs}))
    return d


def test_tables_compare_and_notes(tmp_path, capsys):
    dirs = []
    for s in range(3):
        dirs.append(_run(tmp_path, f"full{s}", "full", s, [
            ("Zandvoort", "learned", 5.0, True), ("IMS", "learned", 4.0, True),
            ("Zandvoort", "zeros", 7.0, True), ("IMS", "zeros", 6.0, s != 1)]))
        dirs.append(_run(tmp_path, f"bc{s}", "no_rl", s, [
            ("Zandvoort", "learned", 6.0, True), ("IMS", "learned", 5.0, True)]))
    rows, notes = collect_rows(dirs + [tmp_path / "missing"])
    assert any("missing" in n for n in notes)
    assert {r["method"] for r in rows} == {"full", "no_rl", "zeros"}
    table = spec_table(PathTrackingProblem.report_spec())(rows, 100, ["Zandvoort"], ["IMS"])
    ims_zeros = [r for r in table if r["scene"] == "IMS" and r["method"] == "zeros"][0]
    assert ims_zeros["status"] == "Failed (1/3)" and ims_zeros["laps"] == "2/3"
    c = compare(rows, 100, "full", "no_rl", "solve_time_ms_mean", ["Zandvoort", "IMS"])
    assert c["n"] == 6 and c["ratio"] < 1 and c["improvement"] > 0
    assert main([str(d) for d in dirs] + ["--out", str(tmp_path / "rep"), "--caps", "100"]) == 0
    # the IMS row and the zero-shot total both show the failure
    assert (tmp_path / "rep" / "report.md").read_text().count("Failed (1/3)") == 2
    assert (tmp_path / "rep" / "cobyla_cap100.csv").is_file()


def _nav_run(tmp_path, name, ablation, seed, episodes):
    d = tmp_path / name
    (d / "eval").mkdir(parents=True)
    (d / "config.yaml").write_text(
        f"exp_name: nav\nseed: {seed}\nablation:\n  name: {ablation}\n"
        "eval:\n  tracks: [straight_0]\n  zero_shot_tracks: [curved_103]\n")
    runs = [{"problem": "navigation", "scene": t, "method": m, "cap": 200, "seed": seed,
             "spawn": sp, "goal_reached": ok,
             "steps": steps + sp, "steer_std": std, "hit_steps": hits, "hit_events": min(hits, 1),
             "solve_time_ms_mean": 5.0} for (t, m, sp, ok, steps, std, hits) in episodes]
    (d / "eval" / "summary.json").write_text(json.dumps({"runs": runs}))
    return d


def test_navigation_tables_pair_spawns_and_mark_failures(tmp_path):
    dirs = []
    for s in range(3):
        eps = []
        for sp in (0, 1):
            eps += [("straight_0", "learned", sp, True, 90 + s, 0.20, 0),
                    ("curved_103", "learned", sp, True, 95 + s, 0.22, 0),
                    ("straight_0", "zeros", sp, True, 130 + s, 0.30, 3),
                    ("curved_103", "zeros", sp, not (s == 2 and sp == 1), 140 + s, 0.31, 5)]
        dirs.append(_nav_run(tmp_path, f"full{s}", "full", s, eps))
    rows, notes = collect_rows(dirs)
    assert not notes and {r["domain"] for r in rows} == {"navigation"}
    table = spec_table(NavigationProblem.report_spec())(rows, 200, ["straight_0"], ["curved_103"])
    z = [r for r in table if r["scene"] == "curved_103" and r["method"] == "zeros"][0]
    assert z["goals"] == "5/6" and z["status"] == "Failed (1/6)"
    tot = [r for r in table if r["split"] == "test" and r["scene"] == "total" and r["method"] == "full"][0]
    assert tot["steps"].startswith("96.5")  # mean over 3 seeds x 2 spawns on the test map
    # pairs are (map, seed, spawn): 6 per map
    c = compare(rows, 200, "full", "zeros", "steps", ["straight_0", "curved_103"])
    assert c["n"] == 12 and c["ratio"] < 0.75 and c["stars"] in ("***", "**")
    res = build_report([tmp_path], tmp_path / "rep", figures=False)
    assert "mppi_cap200" in res["tables"] and (tmp_path / "rep" / "mppi_cap200.csv").is_file()
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "MPPI navigation" in md and "Failed (1/6)" in md and "hit_steps" in md


def test_report_compares_what_the_run_used_its_own_ablation(tmp_path):
    d = _run(tmp_path, "cost0", "cost", 0, [
        ("Zandvoort", "learned", 5.0, True), ("Zandvoort", "previous", 6.0, True),
        ("Zandvoort", "zeros", 7.0, True)])
    res = build_report([d], tmp_path / "rep", figures=False)
    assert not any("rows to compare" in n for n in res["notes"]), res["notes"]
    comps = res["comparisons"]["cobyla_cap100"]
    assert {c["ours"] for c in comps} == {"cost"} and {c["baseline"] for c in comps} == {
        "previous", "zeros"}
    assert "Compared with (ours = cost;" in res["markdown"]
    # an explicit --ours that the runs lack is a note, not a crash
    res = build_report([d], tmp_path / "rep2", figures=False, ours="full")
    assert any("no 'full' rows to compare" in n for n in res["notes"])


def test_report_notes_a_broken_run_without_crashing(tmp_path):
    good = _nav_run(tmp_path, "ok", "full", 0, [("straight_0", "learned", 0, True, 90, 0.2, 0)])
    bad = tmp_path / "bad"
    (bad / "eval").mkdir(parents=True)
    (bad / "eval" / "summary.json").write_text("{ not json")
    res = build_report([good, bad, tmp_path / "absent"], tmp_path / "rep", figures=False)
    assert any("unreadable" in n for n in res["notes"])
    assert any("absent" in n for n in res["notes"])
    assert res["tables"]["mppi_cap200"]
