"""Every entry point's ``--help`` says what it does, shows examples and the config groups
that apply to it (and no others); every argparse argument has help text."""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"

#: entry point -> (what its help must say, groups whose every option it must list, groups
#: it must not mention)
HYDRA_ENTRY_POINTS = {
    "train": ("train a learned warm start", ("env", "solver", "solver/stop", "expert",
                                             "ablation", "exp"), ("budget", "warmstart:", "warmstart  ")),
    "evaluate": ("drive full episodes", ("env", "solver", "solver/stop", "warmstart"),
                 ("ablation", "budget", "expert")),
    "frontier": ("effort-quality frontier", ("solver/stop",), ("ablation", "budget", "expert")),
    "reproduce": ("experiment grid", ("budget",), ("ablation:", "warmstart", "solver/stop")),
}


def _help(name: str) -> tuple[str, str]:
    from torchrl_warmstart.infra.config_schema import register_configs

    register_configs()  # train's structured groups
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(name, return_hydra_config=True)
    return str(cfg.hydra.help.header), str(cfg.hydra.help.template)


def _options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


@pytest.mark.parametrize("name", sorted(HYDRA_ENTRY_POINTS))
def test_hydra_help_describes_shows_examples_and_only_the_groups_that_apply(name):
    what, groups, absent = HYDRA_ENTRY_POINTS[name]
    header, template = _help(name)
    assert header.startswith(f"python -m torchrl_warmstart.{name}: ")
    assert what in header
    examples = [ln for ln in header.splitlines() if ln.strip().startswith("python -m")]
    assert len(examples) >= 2 and "Examples:" in header
    groups_part = template.split("== Config groups", 1)[1].split("== Config (", 1)[0]
    for group in groups:
        for option in _options(group):
            assert option in groups_part, f"{name} --help does not list {group}={option}"
    for group in absent:
        assert group not in groups_part, f"{name} --help lists {group}, which does not apply"
    assert "$CONFIG" in template  # then the config itself


def test_evaluate_help_output_starts_with_the_description_and_an_example():
    env = dict(os.environ, PYTHONPATH=str(REPO))
    out = subprocess.run([sys.executable, "-m", "torchrl_warmstart.evaluate", "--help"],
                         capture_output=True, text=True, env=env, cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("python -m torchrl_warmstart.evaluate: drive full episodes")
    assert "python -m torchrl_warmstart.evaluate warmstart=all" in out.stdout
    groups = out.stdout.split("== Config groups", 1)[1].split("== Config (", 1)[0]
    assert "ablation" not in groups and "budget" not in groups
    assert "scenes:" in out.stdout.split("== Config (", 1)[1]  # the config follows


class _Parsed(Exception):
    def __init__(self, parser):
        super().__init__("parsed")
        self.parser = parser


@pytest.mark.parametrize("module", ["torchrl_warmstart.export", "torchrl_warmstart.calibrate"])
def test_argparse_entry_points_document_every_argument(module, monkeypatch):
    import importlib

    def capture(self, args=None, namespace=None):
        raise _Parsed(self)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", capture)
    mod = importlib.import_module(module)
    with pytest.raises(_Parsed) as info:
        mod.main(["x"])
    parser = info.value.parser
    undocumented = [a.dest for a in parser._actions if not a.help]
    assert not undocumented, f"{module}: arguments without help: {undocumented}"
    text = parser.format_help()
    assert parser.description and "examples:" in text and f"python -m {module}" in text
