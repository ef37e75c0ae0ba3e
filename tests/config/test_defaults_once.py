"""Each default is written once: a Python signature that keeps one for its Python users
agrees with the config group it mirrors, so a second definition cannot drift.

The source is the yaml (``conf/<group>/<option>.yaml``, read by ``group_declaration``) or
the structured schema (:mod:`torchrl_warmstart.infra.config_schema`). Where a Python default
differs from the config on purpose, it is listed here with the reason.
"""
from __future__ import annotations

import dataclasses
import inspect

import pytest

from torchrl_warmstart.infra.config_files import group_declaration
from torchrl_warmstart.infra.config_schema import CollectorConfig, TrainConfig
from torchrl_warmstart.learning.finetune import FinetuneSettings
from torchrl_warmstart.mpc.cobyla import CobylaSolver
from torchrl_warmstart.mpc.mppi import MPPISolver
from torchrl_warmstart.problems.navigation import cost as nav_cost
from torchrl_warmstart.problems.navigation import env as nav_env
from torchrl_warmstart.problems.navigation import model as nav_model
from torchrl_warmstart.problems.navigation.cost import NavCostWeights
from torchrl_warmstart.problems.path_tracking import cost as pt_cost
from torchrl_warmstart.problems.path_tracking import env as pt_env

#: Python defaults that differ from the config group on purpose
ON_PURPOSE = {
    (MPPISolver, "device"): "Python: the CPU (None); the navigation config: auto (CUDA if any)",
    (CobylaSolver, "stop"): "Python: no stop rule; the config composes solver/stop",
    (CobylaSolver, "blocking"): "Python: every step a variable; the config: 5 knots",
    (pt_cost.CostWeights, "speed"): "Python: 0.01, for its constant speed reference (no "
                                    "speed profile); the config: 0.1, to follow the profile",
}


def _defaults(fn) -> dict:
    return {k: p.default for k, p in inspect.signature(fn).parameters.items()
            if p.default is not inspect.Parameter.empty}


def _plain(v):
    return list(v) if isinstance(v, tuple) else v


@pytest.mark.parametrize("solver, option, expected", [
    (MPPISolver, "mppi", {"horizon", "num_samples", "iterations", "temperature", "noise_sigma",
                          "perturbation_cost", "seed", "fallback", "fallback_guard"}),
    (CobylaSolver, "cobyla", {"max_evals", "backend", "rhobeg", "rhoend"}),
])
def test_solver_signature_defaults_are_the_solver_group(solver, option, expected):
    yaml, sig = group_declaration("solver", option), _defaults(solver)
    shared = {k for k in set(sig) & set(yaml) if (solver, k) not in ON_PURPOSE}
    assert expected <= shared, f"{sorted(expected - shared)} not in both"
    drift = {k: (sig[k], yaml[k]) for k in shared if _plain(sig[k]) != yaml[k]}
    assert not drift, (f"{solver.__name__}'s defaults differ from conf/solver/{option}.yaml "
                       f"(signature, yaml): {drift}; change one, or list it in ON_PURPOSE")
    for (cls, k) in ON_PURPOSE:
        if cls is solver:
            assert _plain(sig[k]) != yaml[k], f"{k} agrees now: drop it from ON_PURPOSE"


def test_nav_cost_weights_are_the_mppi_group_and_the_nav_env():
    weights = group_declaration("solver", "mppi")["weights"]
    weights["vehicle_radius"] = group_declaration("env", "nav")["vehicle_radius"]
    assert dataclasses.asdict(NavCostWeights()) == weights


def _with_default(key: str, *modules) -> list:
    """The functions and classes of ``modules`` with a default of ``key``."""
    out = []
    for m in modules:
        for obj in vars(m).values():
            if callable(obj) and getattr(obj, "__module__", None) == m.__name__:
                try:
                    if key in _defaults(obj):
                        out.append(obj)
                except (TypeError, ValueError):  # no signature
                    pass
    return out


@pytest.mark.parametrize("modules, option", [
    ((nav_cost, nav_model, nav_env), "mppi"),
    ((pt_cost, pt_env), "cobyla"),
])
def test_v_ref_defaults_are_the_solver_group(modules, option):
    found = _with_default("v_ref", *modules)
    assert found
    v_ref = group_declaration("solver", option)["v_ref"]
    drift = [f.__qualname__ for f in found if _defaults(f)["v_ref"] != v_ref]
    assert not drift, f"v_ref defaults of {drift} differ from conf/solver/{option}.yaml's {v_ref}"


def test_path_tracking_weights_and_speed_profile_are_the_cobyla_group():
    from torchrl_warmstart.problems.path_tracking.tracks.speed_profile import SpeedProfile

    yaml = group_declaration("solver", "cobyla")
    weights = dataclasses.asdict(pt_cost.CostWeights())
    assert set(weights) == set(yaml["weights"])
    drift = {k: (v, yaml["weights"][k]) for k, v in weights.items()
             if v != yaml["weights"][k] and (pt_cost.CostWeights, k) not in ON_PURPOSE}
    assert not drift, f"CostWeights differs from conf/solver/cobyla.yaml's weights: {drift}"
    profile = dataclasses.asdict(SpeedProfile())
    assert {k: profile[k] for k in yaml["speed_profile"]} == yaml["speed_profile"]


def test_finetune_settings_defaults_are_the_train_config():
    fields = {f.name: f.default for f in dataclasses.fields(FinetuneSettings)
              if f.default is not dataclasses.MISSING}
    schema = {**{f.name: f.default for f in dataclasses.fields(CollectorConfig)},
              "seed": TrainConfig.seed, "progress_bar": TrainConfig.progress_bar}
    shared = set(fields) & set(schema)
    assert shared >= {"utd_ratio", "critic_warmup_frames", "init_random_frames",
                      "checkpoint_every", "num_workers", "sync", "seed", "progress_bar"}
    assert {k: fields[k] for k in shared} == {k: schema[k] for k in shared}


def test_the_logger_defaults_are_the_logger_config():
    """The loggers read the schema's defaults and backends (both in ``infra``): no literal."""
    import re

    from torchrl_warmstart.infra import loggers
    from torchrl_warmstart.infra.config_schema import LOGGER_BACKENDS, LoggerConfig

    assert loggers.LOGGER_BACKENDS is LOGGER_BACKENDS
    src = inspect.getsource(loggers.make_logger)
    assert not re.findall(r'logger_cfg\.get\("\w+", "[^"]*"\)', src)  # a literal default
    read = set(re.findall(r'logger_cfg\.get\("(\w+)", LoggerConfig\.(\w+)\)', src))
    assert read == {("backend", "backend"), ("mode", "mode"), ("project", "project")}
    assert {"backend", "mode", "project"} <= set(vars(LoggerConfig()))


@pytest.mark.parametrize("command, extra", [("evaluate", ("verdict",)), ("frontier", ())])
def test_the_command_keys_are_read_from_its_yaml(command, extra):
    from omegaconf import OmegaConf

    from torchrl_warmstart.infra import config_checks as checks
    from torchrl_warmstart.infra.config_files import conf_dir

    keys = getattr(checks, f"{command.upper()}_KEYS")
    raw = OmegaConf.load(conf_dir() / f"{command}.yaml")
    own = set(raw) - {"defaults", "hydra"}
    assert set(keys) == own | {"env", "solver", "warmstart"} | set(extra)
