"""Issue 28 A: ``env=X`` brings X's solver group (and train the expert of the same name);
an explicit ``solver=`` wins; a solver group the problem cannot use is refused at start-up,
naming the problem's own."""
from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_warmstart.config import load_group
from torchrl_warmstart.config.builders import with_problem_groups
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.problems import make_problem
from torchrl_warmstart.problems.registry import problem_of_config

REPO = Path(__file__).resolve().parents[2]
CONF = str(REPO / "conf")
ENVS = sorted(p.stem for p in (REPO / "conf" / "env").glob("*.yaml"))


def _compose(name, *overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return compose(name, overrides=list(overrides), return_hydra_config=True)


def _plain(node):
    return OmegaConf.to_container(node, resolve=True)


@pytest.mark.parametrize("env", ENVS)
@pytest.mark.parametrize("command", ["train", "evaluate", "frontier"])
def test_each_env_brings_its_problems_solver_group(command, env):
    cfg = _compose(command, f"env={env}")
    option = problem_of_config(cfg.env).default_solver_group
    assert cfg.hydra.runtime.choices.solver == option  # the env file and the class agree
    assert _plain(cfg.solver) == _plain(load_group("solver", option))
    if command == "train":
        assert cfg.hydra.runtime.choices.expert == option
        assert _plain(cfg.expert) == _plain(load_group("expert", option))


def test_env_pendulum_resolves_to_mppi_without_solver():
    for command in ("train", "evaluate"):
        cfg = _compose(command, "env=pendulum")
        assert cfg.solver.name == "mppi" and cfg.solver.num_samples == 128
        make_problem(cfg.env, cfg.solver, cfg.get("expert"))  # fits
    # a field override lands on the env's solver group (composed before the overrides)
    assert _compose("evaluate", "env=pendulum", "solver.num_samples=64").solver.num_samples == 64


def test_an_explicit_solver_wins_and_experiments_keep_theirs():
    cfg = _compose("evaluate", "env=nav", "solver=cobyla")
    assert cfg.hydra.runtime.choices.solver == "cobyla"
    cfg = _compose("train", "+exp=pendulum_smoke")
    assert (cfg.hydra.runtime.choices.solver, cfg.hydra.runtime.choices.expert) == \
        ("pendulum_mppi", "pendulum_mppi")
    cfg = _compose("train", "env=pendulum", "expert=cobyla")
    assert (cfg.hydra.runtime.choices.solver, cfg.hydra.runtime.choices.expert) == \
        ("pendulum_mppi", "cobyla")


@pytest.mark.parametrize("env, solver, fix", [
    ("pendulum", "cobyla", "use solver=pendulum_mppi (env=pendulum brings"),
    ("pendulum", "mppi", "use solver=pendulum_mppi"),
    ("nav", "pendulum_mppi", "use solver=mppi (env=nav brings"),
    ("nav", "cobyla", "use solver=mppi"),
    ("f1tenth", "mppi", "use solver=cobyla (env=f1tenth brings"),
])
def test_a_solver_the_problem_cannot_use_is_refused_naming_the_fix(tmp_path, env, solver, fix):
    from torchrl_warmstart.evaluate import evaluate

    cfg = _compose("evaluate", f"env={env}", f"solver={solver}", f"output_dir={tmp_path / 'o'}")
    del cfg.hydra
    with pytest.raises(ConfigError, match="does not fit|another problem's solver group") as err:
        evaluate(cfg, tmp_path / "o")
    assert fix in str(err.value)
    assert not (tmp_path / "o").exists()  # refused before any work


def test_a_mistyped_key_is_not_called_another_problems_group():
    solver = OmegaConf.merge(load_group("solver", "pendulum_mppi"), {"num_sampels": 3})
    with pytest.raises(ConfigError, match=r"\['num_sampels'\]") as err:
        make_problem(load_group("env", "pendulum"), solver)
    assert "another problem" not in str(err.value)


def test_a_python_config_without_solver_takes_the_problems_own(tmp_path):
    c = with_problem_groups({"env": _plain(load_group("env", "pendulum"))}, ("solver", "expert"))
    assert c["solver"] == _plain(load_group("solver", "pendulum_mppi"))
    assert c["expert"] == _plain(load_group("expert", "pendulum_mppi"))
    given = {"env": {}, "solver": {"name": "mine"}}
    assert with_problem_groups(given)["solver"] == {"name": "mine"}  # kept as given

    from torchrl_warmstart.evaluate import evaluate

    summary = evaluate({"env": _plain(load_group("env", "pendulum")), "scenes": ["default"],
                        "methods": ["zeros"], "caps": [16], "seeds": [0], "max_steps": 2,
                        "progress_bar": False, "verdict": False}, tmp_path / "o")
    assert summary["config"]["solver"]["name"] == "mppi" and summary["runs"][0]["steps"] == 2


def test_an_env_file_read_as_is_keeps_no_defaults_key():
    env = OmegaConf.load(REPO / "conf" / "env" / "pendulum.yaml")
    assert "defaults" in env  # the declaration of its solver group
    p = make_problem(env, load_group("solver", "pendulum_mppi"))
    assert "defaults" not in p.env_cfg
    assert "defaults" not in load_group("env", "pendulum")


def test_a_plug_in_env_brings_its_solver_group_too():
    examples = REPO / "examples" / "point_mass" / "conf"
    cfg = _compose("train", f"hydra.searchpath=[file://{examples}]", "env=point_mass")
    assert (cfg.hydra.runtime.choices.solver, cfg.hydra.runtime.choices.expert) == \
        ("point_mass", "point_mass")
