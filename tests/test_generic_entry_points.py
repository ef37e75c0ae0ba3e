"""The entry points and the report work for any problem, not only path tracking (issue 17)."""
from __future__ import annotations

import json

import pytest

from torchrl_warmstart.calibrate import main as calibrate_main
from torchrl_warmstart.config import load_group
from torchrl_warmstart.evaluate import scene_names
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.problems import ReportSpec, get_problem_class, make_problem
from torchrl_warmstart.problems.pendulum.problem import PendulumProblem
from torchrl_warmstart.report import spec_table


@pytest.fixture(scope="module")
def pendulum():
    return make_problem(load_group("env", "pendulum"), load_group("solver", "pendulum_mppi"))


def test_scenes_with_tracks_as_its_alias(pendulum):
    assert scene_names({"scenes": ["heavy"]}, pendulum) == ["heavy"]
    assert scene_names({"tracks": ["heavy"]}, pendulum) == ["heavy"]  # the alias
    assert scene_names({}, pendulum) == pendulum.scene_names("test")  # default: test scenes
    with pytest.raises(ConfigError, match="differ"):
        scene_names({"scenes": ["heavy"], "tracks": ["long"]}, pendulum)
    with pytest.raises(ConfigError, match=r"scenes=\[heavy\]"):
        scene_names({"scenes": "heavy"}, pendulum)


def test_a_problem_is_found_from_a_module_class_path():
    cls = get_problem_class("torchrl_warmstart.problems.pendulum.problem:PendulumProblem")
    assert cls is PendulumProblem
    with pytest.raises(ConfigError, match="cannot import"):
        get_problem_class("no_such_module_xyz:Problem")
    with pytest.raises(ConfigError, match="not a subclass"):
        get_problem_class("torchrl_warmstart.problems.state_space.ops:angle_error")


def test_the_generic_report_table_reads_generic_summary_rows():
    spec = ReportSpec(title="demo", table_prefix="demo")  # what Problem.report_spec() gives
    rows = [{"scene": "a", "method": m, "cap": 10, "seed": s, "success": s != 1,
             "solve_time_ms_mean": 1.0 + s, "n_evals_mean": 10.0} for m in ("zeros", "full")
            for s in range(3)]
    table = spec_table(spec)(rows, 10, ["a"], [])
    z = [r for r in table if r["scene"] == "a" and r["method"] == "zeros"][0]
    assert z["successes"] == "2/3" and z["status"] == "Failed (1/3)"
    assert z["solve_time_ms_mean"] == "2.00 +- 0.82"


def test_calibrate_runs_for_an_mppi_problem(tmp_path, capsys):
    out = tmp_path / "cal.json"
    assert calibrate_main(["--env", "pendulum", "--scenes", "default", "--states", "3",
                           "--driver-cap", "16", "--out", str(out)]) == 0
    cal = json.loads(out.read_text())
    assert cal["problem"] == "pendulum" and cal["n"] == 3 and cal["scenes"] == ["default"]
    assert cal["quality_max"] >= 0 and "rad" in cal["quality_unit"]
