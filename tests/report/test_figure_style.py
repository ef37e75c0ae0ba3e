"""What a reader sees in the figures: honest axis labels and titles, one colour per method
in every figure (the palette of :mod:`torchrl_warmstart.infra.plotting`), outline
histograms that do not hide each other, readable log ticks, an overview that shows
quality beside effort and no flat training curve, and a navigation figure per map with
the trajectories and the hits."""
from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from torchrl_warmstart.infra import plotting
from torchrl_warmstart.infra.plotting import method_color, method_style
from torchrl_warmstart.problems import get_problem_class

METHODS = ("zeros", "previous", "learned")


@pytest.fixture
def figures(monkeypatch):
    """Every figure saved through the shared writer, kept open for inspection."""
    kept = []

    def keep(fig, path):
        fig.canvas.draw()
        kept.append(fig)
        Path(path).write_bytes(b"")
        return Path(path)

    from torchrl_warmstart.problems.navigation import figures as nav_figures
    from torchrl_warmstart.report.figures import frontier

    for module in (plotting, frontier, nav_figures):  # the modules that bound it at import
        monkeypatch.setattr(module, "_save", keep)
    yield kept
    plt = plotting._plt()
    for f in kept:
        plt.close(f)


def _rows(problem: str, done: dict[str, bool]) -> list[dict]:
    rows = []
    for j, scene in enumerate(("a", "b")):
        for i, m in enumerate(METHODS):
            rows.append({"scene": scene, "method": m, "cap": 200, "seed": 0, "episodes": 1,
                         "n_evals_mean": 200.0 - 50 * i, "steps": 100.0 - 10 * i,
                         "xte_abs_mean": 0.04 - 0.005 * i, "hit_steps": float(i + j),
                         "angle_error_mean": 0.3 - 0.05 * i, "steer_std": 0.2 - 0.02 * i,
                         "completed": done.get(m, True), "lap_completed": done.get(m, True),
                         "goal_reached": done.get(m, True), "swung_up": done.get(m, True)})
    return rows


def _texts(fig) -> str:
    out = [fig._suptitle.get_text() if fig._suptitle else ""]
    for ax in fig.axes:
        out += [ax.get_ylabel(), ax.get_xlabel(), ax.get_title()]
        out += [t.get_text() for t in ax.texts]
    for leg in fig.legends:
        out += [t.get_text() for t in leg.get_texts()]
    return "\n".join(out)


@pytest.mark.parametrize("problem", ["path_tracking", "navigation", "pendulum"])
def test_overview_labels_say_what_they_show(problem, figures, tmp_path):
    from torchrl_warmstart.report.verdict import overview_figure

    spec = get_problem_class(problem).report_spec()
    overview_figure(_rows(problem, {"zeros": False}), spec, tmp_path / "o.png")
    text = _texts(figures[-1])
    assert "steps per step" not in text and "uprigh " not in text and "uprigh done" not in text
    from torchrl_warmstart.report.verdict import _MISSED

    assert _MISSED[spec.done_column] in text  # the failed episodes' cross, in the legend
    for ax in figures[-1].axes:  # no hatched bars (and so no hatched legend swatch)
        assert not any(p.get_hatch() for p in ax.patches)
    if spec.quality:  # quality beside effort
        assert any(ax.get_ylabel() == spec.quality_label for ax in figures[-1].axes)


def test_overview_colours_are_the_palette(figures, tmp_path):
    from torchrl_warmstart.report.verdict import overview_figure

    spec = get_problem_class("path_tracking").report_spec()
    overview_figure(_rows("path_tracking", {}), spec, tmp_path / "o.png")
    import matplotlib.colors as mc

    ax = figures[-1].axes[0]
    bars = [p for p in ax.patches if p.get_width() > 0]
    colours = {mc.to_hex(p.get_facecolor()) for p in bars}
    assert colours == {mc.to_hex(method_color(m)) for m in METHODS}


def test_overview_leaves_out_a_constant_training_curve(figures, tmp_path, monkeypatch):
    from torchrl_warmstart.report import verdict

    series = {"bc_val_loss": np.c_[np.arange(5), np.linspace(1, 0.2, 5)],
              "reward": np.c_[np.arange(5) * 100, np.linspace(-2, -1, 5)],
              "n_evals": np.c_[np.arange(5) * 100, np.full(5, 200.0)]}  # MPPI: fixed samples
    monkeypatch.setattr(verdict, "_scalar_series", lambda run, m: series[m])
    spec = get_problem_class("navigation").report_spec()
    verdict.overview_figure(_rows("navigation", {}), spec, tmp_path / "o.png", run_dir=tmp_path)
    titles = [ax.get_title() for ax in figures[-1].axes]
    assert "training: n_evals" not in titles
    assert "training: reward" in titles and "training: bc_val_loss" in titles


def _line_colours(ax) -> dict[str, str]:
    import matplotlib.colors as mc

    return {ln.get_label().split(" ")[0]: mc.to_hex(ln.get_color()) for ln in ax.lines
            if ln.get_label() in METHODS or ln.get_label().split(" ")[0] in METHODS}


def test_paths_use_the_palette_and_differ_in_style(tmp_path, gen_track, monkeypatch):
    import matplotlib.colors as mc

    from torchrl_warmstart.problems.path_tracking import plots

    seen = {}
    real = plots.atomic_write

    def spy(path, write):
        fig = plots._pyplot().gcf()
        seen["fig"] = fig
        return real(path, write)

    monkeypatch.setattr(plots, "atomic_write", spy)
    xy = gen_track.xy[:200]
    plots.plot_paths(gen_track, {m: xy + 0.01 * i for i, m in enumerate(METHODS)},
                     tmp_path / "p.png", failed=["zeros"])
    for ax in seen["fig"].axes:
        colours = _line_colours(ax)
        assert colours == {m: mc.to_hex(method_color(m)) for m in METHODS}
        styles = {ln.get_label().split(" ")[0]: ln.get_linestyle() for ln in ax.lines
                  if ln.get_label().split(" ")[0] in METHODS}
        assert len(set(styles.values())) == 3  # told apart even where they overlap
    assert len(seen["fig"].axes) == 2  # the whole track and the zoom on its tightest corner


def test_evaluation_histograms_are_outlines(tmp_path, monkeypatch):
    from torchrl_warmstart.problems.path_tracking import plots

    seen = {}
    real = plots.atomic_write
    monkeypatch.setattr(plots, "atomic_write",
                        lambda p, w: (seen.setdefault("fig", plots._pyplot().gcf()), real(p, w))[1])
    rng = np.random.default_rng(0)
    plots.plot_eval_histogram({m: rng.integers(1, 100, 300) for m in METHODS},
                              tmp_path / "h.png", 100)
    ax = seen["fig"].axes[0]
    patches = ax.patches
    assert patches and all(not p.get_fill() for p in patches)  # no bar hides another
    import matplotlib.colors as mc

    assert {mc.to_hex(p.get_edgecolor()) for p in patches} == \
        {mc.to_hex(method_color(m)) for m in METHODS}


def test_lap_profile_uses_the_palette(tmp_path, gen_track, monkeypatch):
    import matplotlib.colors as mc

    from torchrl_warmstart.problems.path_tracking import lap_profile

    seen = {}
    real = lap_profile.atomic_write
    monkeypatch.setattr(lap_profile, "atomic_write",
                        lambda p, w: (seen.setdefault("fig", plotting._plt().gcf()), real(p, w))[1])
    n = 50
    recs = {m: {"progress": np.linspace(0, 1, n), "xte": np.full(n, 0.01 * (i + 1)),
                "n_evals": np.full(n, 10.0 * (i + 1))} for i, m in enumerate(METHODS)}
    lap_profile.plot_lap_profile(gen_track, recs, tmp_path / "l.png", cap=100)
    ax = seen["fig"].axes[1]
    assert [mc.to_hex(ln.get_color()) for ln in ax.lines if ln.get_color() != "k"] == \
        [mc.to_hex(method_color(m)) for m in METHODS]


def test_frontier_x_ticks_do_not_overlap(figures, tmp_path):
    from torchrl_warmstart.report.figures.frontier import frontier_figure

    table = [{"method": m, "cap": c, "solve_time_ms_mean": t * (1 + i * 0.1),
              "xte_abs_mean": 0.03, "laps_completed": 3, "tracks": 3}
             for i, m in enumerate(METHODS) for c, t in ((1, 0.25), (10, 0.4), (100, 0.9))]
    ratios = {m: np.ones((4, 3)) for m in METHODS}
    frontier_figure(table, ratios, [1, 10, 100], tmp_path / "f.png")
    fig = figures[-1]
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        boxes = [t.get_window_extent(renderer) for t in ax.get_xticklabels()
                 if t.get_text() and t.get_visible()]
        boxes.sort(key=lambda b: b.x0)
        for a, b in zip(boxes, boxes[1:]):
            assert a.x1 <= b.x0, f"{ax.get_title()}: x tick labels overlap"
        minor = [t for t in ax.xaxis.get_minorticklabels() if t.get_text()]
        assert not minor


def test_navigation_evaluation_draws_map_paths_and_hits(tmp_path, monkeypatch):
    from torchrl_warmstart.problems.navigation import figures as nav_figures
    from torchrl_warmstart.problems.navigation.maps import get_map

    drawn = {}

    def spy(nav_map, recs, path, title="", map_root=None):
        drawn[Path(path).name] = (nav_map.name, sorted(recs), title)
        return Path(path)

    monkeypatch.setattr(nav_figures, "nav_paths", spy)
    nav = get_map("curved_103")
    n = 20
    recs = {"x": np.linspace(0, 10, n), "y": np.zeros(n), "hit": np.r_[np.zeros(n - 2), 1, 1]}
    episodes = {("curved_103", m, 200, 0, 0): SimpleNamespace(records=recs, success=m != "zeros")
                for m in METHODS}
    problem = get_problem_class("navigation").__new__(get_problem_class("navigation"))
    written = problem.episode_figures(episodes, {"curved_103": nav}, list(METHODS), [200], [0],
                                      tmp_path)
    assert [p.name for p in written] == ["paths_curved_103_cap200.png"]
    name, methods, title = drawn["paths_curved_103_cap200.png"]
    assert name == "curved_103" and methods == sorted(METHODS) and "zeros no goal" in title


def test_nav_paths_marks_hits_in_the_method_colour(figures, tmp_path):
    import matplotlib.colors as mc

    from torchrl_warmstart.problems.navigation.figures import nav_paths

    n = 20
    recs = {m: {"x": np.linspace(-2, 2, n) + i, "y": np.linspace(5, 40, n),
                "hit": np.r_[np.zeros(n - 3), 1, 1, 1] * (i > 0)} for i, m in enumerate(METHODS)}
    nav_paths("curved_103", recs, tmp_path / "n.png")
    ax = figures[-1].axes[0]
    hits = [ln for ln in ax.lines if ln.get_marker() == "x" and len(ln.get_xdata()) == 3]
    assert {mc.to_hex(ln.get_color()) for ln in hits} == \
        {mc.to_hex(method_color(m)) for m in ("previous", "learned")}
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "learned (3 hit steps)" in labels and "zeros (0 hit steps)" in labels


def test_one_colour_per_method():
    named = ("zeros", "previous", "no_bc", "no_rl", "no_dagger", "self_supervised", "full", "cost")
    assert len({method_color(m) for m in named}) == len(named)
    assert method_color("learned") == method_color("full")  # the learned start, by either name
    assert method_style("zeros")["linestyle"] != method_style("learned")["linestyle"]
