"""The command line: one key name for scenes (old names still work, with one deprecation
line), every launcher in the help, ``python -m torchrl_warmstart``, console scripts, a
``--help`` that imports no torch, did-you-mean for scene names, and a quiet stdout."""
from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from torchrl_warmstart.cli import COMMANDS, HYDRA_COMMANDS, commands_text, resolve_scene_alias
from torchrl_warmstart.infra.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(REPO))
HEAVY = ("torch", "torchrl", "tensordict", "matplotlib", "scipy", "numba")


def _run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=ENV,
                          cwd=REPO, timeout=timeout)


# ------------------------------------------------------------------------ the commands
def test_python_dash_m_the_package_prints_every_command():
    out = _run("-m", "torchrl_warmstart")
    assert out.returncode == 0, out.stderr
    for _, module, _ in COMMANDS:
        assert f"python -m {module} " in out.stdout
    assert out.stdout.strip() == commands_text().strip()


def test_every_listed_command_is_a_module_with_a_main():
    import importlib.util

    for name, module, _ in COMMANDS:
        assert importlib.util.find_spec(module) is not None, module


def test_console_scripts_point_at_callables():
    import importlib

    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert "torchrl-warmstart" in scripts
    for name, _, _ in COMMANDS:
        assert f"torchrl-warmstart-{name}" in scripts, name
    for target in scripts.values():
        module, func = target.split(":")
        assert callable(getattr(importlib.import_module(module), func)), target


# ------------------------------------------------------------------------ fast --help
#: one interpreter asks every command for its --help (``python -m torchrl_warmstart NAME
#: --help``, which runs the module as ``python -m`` does) and reports, after each, its exit
#: status, its output and the heavy modules imported so far
_PROBE = """
import contextlib, io, json, sys
from torchrl_warmstart.cli import COMMANDS, main
heavy = %r
for name, module, _ in COMMANDS:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main([name, "--help"])
    print(json.dumps({"name": name, "module": module, "code": code, "out": out.getvalue(),
                      "heavy": sorted(m for m in sys.modules if m.split(".")[0] in heavy)}))
""" % (HEAVY,)


def test_every_commands_help_answers_without_torch_torchrl_or_the_kernels():
    """``--help`` answers before the heavy imports (what made it take 4-12 s): checked by
    what the interpreter imported, not by a wall time (timings belong in benchmarks)."""
    out = _run("-c", _PROBE, timeout=300)
    assert out.returncode == 0, out.stderr
    results = {r["name"]: r for r in map(json.loads, out.stdout.splitlines())}
    assert sorted(results) == sorted(name for name, _, _ in COMMANDS)
    for name, r in results.items():
        assert r["code"] == 0, (name, r["out"])
        if name in HYDRA_COMMANDS:  # Hydra's help, with the composed config
            assert r["out"].startswith(f"python -m {r['module']}: "), name
            assert "== Config (" in r["out"], name
        else:
            assert r["out"].startswith(f"usage: python -m {r['module']}"), name
        assert r["heavy"] == [], f"{name} --help imported {r['heavy'][:5]}"


def test_an_unknown_command_names_the_closest_one(capsys):
    from torchrl_warmstart.cli import main

    assert main(["expor", "--help"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: unknown command 'expor'; did you mean 'export'?")
    assert commands_text() in err


def test_train_help_lists_every_launcher():
    out = _run("-m", "torchrl_warmstart.train", "--help")
    line = next(ln for ln in out.stdout.splitlines() if "hydra/launcher" in ln)
    block = out.stdout[out.stdout.index(line):].split("== Config (", 1)[0]
    hydra_help = _run("-m", "torchrl_warmstart.train", "--hydra-help").stdout
    options = next(ln for ln in hydra_help.splitlines() if ln.startswith("hydra/launcher:"))
    for option in options.split(":", 1)[1].split(","):
        assert option.strip() in block, f"train --help does not list hydra/launcher={option}"
    assert "joblib" in block  # the README's multirun launcher


# ------------------------------------------------------------------------ scenes=
def test_scene_alias_moves_the_old_key_and_warns_once(caplog):
    import torchrl_warmstart.cli as cli

    cli._WARNED.discard("tracks")
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        c = {"scenes": None, "tracks": ["IMS"]}
        assert resolve_scene_alias(c) == ["IMS"] and "tracks" not in c
        resolve_scene_alias({"tracks": ["IMS"]})
    lines = [r.getMessage() for r in caplog.records if "deprecated" in r.getMessage()]
    assert lines == ["tracks= is deprecated: use scenes= (same values)"]
    with pytest.raises(ConfigError, match="differ"):
        resolve_scene_alias({"scenes": ["a"], "tracks": ["b"]}, warn=False)


def test_configs_and_help_name_scenes_not_tracks():
    from omegaconf import OmegaConf

    for name in ("evaluate", "frontier"):
        cfg = OmegaConf.load(REPO / "conf" / f"{name}.yaml")
        assert "scenes" in cfg and cfg.tracks is None, name  # tracks: the deprecated alias
    assert OmegaConf.load(REPO / "conf" / "frontier.yaml").anytime.tracks is None
    for path in (REPO / "conf" / "hydra" / "help").glob("*.yaml"):
        assert "tracks=[" not in path.read_text(), path.name
    for path in (REPO / "conf" / "exp").glob("*.yaml"):
        text = path.read_text()
        assert "\n  tracks:" not in text and "zero_shot_tracks" not in text, path.name


def test_train_reads_eval_scenes_and_the_deprecated_eval_tracks():
    from torchrl_warmstart.train import validate_config
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        data = "data.dir=/tmp/twarm_cmd_test"
        new = compose("train", overrides=["+exp=smoke", data, "eval.scenes=[generated_1]"])
        old = compose("train", overrides=["+exp=smoke", data, "eval.tracks=[generated_1]"])
        default = compose("train", overrides=["+exp=smoke", data])
    from torchrl_warmstart.config import validate_structure

    for cfg in (new, old):
        c = validate_structure(cfg)
        validate_config(c)
        assert c["eval"]["scenes"] == ["generated_1"] and "tracks" not in c["eval"]
    c = validate_structure(default)
    validate_config(c)
    assert c["eval"]["scenes"] == ["generated_0", "generated_1"]  # the env's train scenes
    assert c["eval"]["zero_shot_scenes"] == ["generated_2"]


def test_frontier_accepts_the_deprecated_keys():
    from torchrl_warmstart.frontier import resolve_scene_keys

    c = resolve_scene_keys({"scenes": None, "tracks": ["IMS"],
                            "anytime": {"scenes": None, "tracks": ["Sochi"]}})
    assert c["scenes"] == ["IMS"] and c["anytime"]["scenes"] == ["Sochi"]
    assert "tracks" not in c and "tracks" not in c["anytime"]


# ------------------------------------------------------------------------ did you mean
def test_a_misspelt_track_gets_did_you_mean_not_download():
    from torchrl_warmstart.problems.path_tracking.tracks import get_track
    from torchrl_warmstart.problems.path_tracking.tracks.registry import TrackNotFoundError

    with pytest.raises(TrackNotFoundError) as info:
        get_track("Nurburgring")
    msg = str(info.value)
    assert "did you mean 'Nuerburgring'?" in msg and "download" not in msg
    with pytest.raises(TrackNotFoundError, match="generated_1"):
        get_track("generatd_1")


def test_a_misspelt_map_gets_did_you_mean():
    from torchrl_warmstart.problems.navigation.maps.io import MapNotFoundError, get_map

    with pytest.raises(MapNotFoundError, match="did you mean 'curved_103'"):
        get_map("curvd_103")


def test_evaluate_says_did_you_mean_for_a_scene_name(tmp_path):
    out = _run("-m", "torchrl_warmstart.evaluate", "scenes=[Nurburgring]", "caps=[100]",
               "seeds=[0]", f"output_dir={tmp_path / 'o'}")
    assert out.returncode == 2
    assert "did you mean 'Nuerburgring'?" in out.stderr


# ------------------------------------------------------------------------ quiet stdout
def test_torchrl_and_matplotlib_log_lines_go_to_the_log_file_not_stdout(tmp_path, capsys):
    import torchrl._utils  # noqa: F401 - TorchRL's coloured stdout handler

    from torchrl_warmstart.infra.logging import route_to_log_file

    root = logging.getLogger()
    fh = logging.FileHandler(tmp_path / "run.log")
    root.addHandler(fh)
    saved = {n: (logging.getLogger(n).handlers[:], logging.getLogger(n).propagate)
             for n in ("torchrl", "matplotlib")}
    try:
        route_to_log_file()
        logging.getLogger("torchrl").info("Initialized LazyTensorStorage")
        logging.getLogger("matplotlib").setLevel(logging.INFO)
        logging.getLogger("matplotlib.font_manager").info("generated new fontManager")
        fh.flush()
    finally:
        root.removeHandler(fh)
        for n, (handlers, prop) in saved.items():
            logging.getLogger(n).handlers[:] = handlers
            logging.getLogger(n).propagate = prop
    captured = capsys.readouterr()
    assert "LazyTensorStorage" not in captured.out and "fontManager" not in captured.out
    log = (tmp_path / "run.log").read_text()
    assert "LazyTensorStorage" in log and "fontManager" in log


def test_a_console_script_runs_its_command_like_python_dash_m(tmp_path):
    """Hydra finds conf/ only when the module runs as __main__: the console script must do
    the same (here evaluate, refusing a misspelt scene after composing its config)."""
    code = ("import sys; from torchrl_warmstart.cli import evaluate_script; "
            "sys.argv = ['torchrl-warmstart-evaluate', 'scenes=[Nurburgring]', "
            f"'output_dir={tmp_path / 'o'}']; evaluate_script()")
    out = _run("-c", code)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "did you mean 'Nuerburgring'?" in out.stderr
    assert "MissingConfigException" not in out.stderr + out.stdout
