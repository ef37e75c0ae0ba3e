"""The README stays true: its numbers agree with the configs, its commands name modules,
experiments and config options that exist, its links resolve, and it uses no words that
only the developers know. Fast: it reads files, it runs nothing."""
from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest
from omegaconf import OmegaConf

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text(encoding="utf-8")
FLAT = " ".join(README.split())  # phrases may wrap across lines
GUIDE = REPO / "docs" / "guide.md"
DOCS = [README] + ([GUIDE.read_text(encoding="utf-8")] if GUIDE.is_file() else [])
CONF = REPO / "conf"

#: pages other contributors add; the README links them before they land
PENDING_PAGES = {"docs/controller.md", "docs/stop_rules.md", "docs/bring_your_own_problem.md",
                 "docs/self_supervised_warm_start.md"}


def _conf(*parts: str):
    return OmegaConf.load(CONF.joinpath(*parts))


def test_the_quick_start_commands_are_there_exactly():
    assert "bash setup.sh && .venv/bin/python -m torchrl_warmstart.train +exp=f1_cobyla" in README
    assert "bash setup.sh && .venv/bin/python -m pytest" in README  # CI runs this line
    assert README.count("**What you should see.**") >= 3
    assert "MEASURE_" not in README


def test_the_stop_target_matches_the_config():
    f_target = float(_conf("solver", "stop", "cost.yaml").f_target)
    for text in DOCS:
        for found in re.findall(r"`?f_target`?\s*(?:=|:|\()\s*([0-9.]+)", text):
            assert float(found) == f_target, f"f_target {found} in the docs, {f_target} in the config"
        for found in re.findall(r"cost at most ([0-9]+\.[0-9]+)", text):
            assert float(found) == f_target, f"'cost at most {found}': the config says {f_target}"


def test_no_counts_that_go_stale():
    for text in DOCS:
        assert not re.search(r"\b\d{2,5} tests\b", text), "a test count goes stale: drop it"


def test_no_words_only_the_developers_know():
    for word in ("this round", "Algorithm 1", "Algorithm 2", "Domain A", "Domain B", "issue 1"):
        assert word not in README.replace("issue 20", ""), word
    # MPPI's budget is its samples, never a cap or "K 200"
    assert not re.search(r"\bK\s*=?\s*\d{2,}", README)


def test_the_scenes_and_the_expert_named_match_the_configs():
    env = _conf("env", "f1tenth.yaml")
    assert ", ".join(env.train_tracks[:-1]) + " and " + env.train_tracks[-1] in FLAT
    assert "(" + ", ".join(env.test_tracks) + ")" in FLAT
    nav = _conf("env", "nav.yaml")
    assert f"Maps: {len(nav.train_maps)} training, {len(nav.test_maps)} test" in FLAT
    expert = _conf("expert", "cobyla.yaml")
    assert f"cap of {int(expert.max_evals)} from zeros" in FLAT
    nav_exp = _conf("exp", "nav_mppi.yaml")
    solver = _conf("solver", "mppi.yaml")
    ratio = nav_exp.expert.num_samples / solver.num_samples
    assert ratio == nav_exp.expert.iterations / solver.iterations
    assert f"MPPI with {ratio:g}x the samples and iterations" in FLAT


def test_every_experiment_and_config_option_named_exists():
    for text in DOCS:
        for exp in set(re.findall(r"\+exp=([A-Za-z0-9_<]+)", text)):
            if exp.startswith("<"):
                continue
            found = [CONF / "exp" / f"{exp}.yaml",
                     *CONF.parent.glob(f"examples/*/conf/exp/{exp}.yaml")]
            assert any(f.is_file() for f in found), f"+exp={exp} does not exist"
        for group in ("env", "solver", "expert", "ablation", "warmstart", "budget", "solver/stop"):
            for opt in set(re.findall(rf"(?<![\w./]){re.escape(group)}=([a-z_0-9]+)", text)):
                assert (CONF / group / f"{opt}.yaml").is_file(), f"{group}={opt} does not exist"


def test_every_module_named_exists():
    for text in DOCS:
        for mod in set(re.findall(r"python -m (torchrl_warmstart[\w.]*)", text)):
            assert importlib.util.find_spec(mod.rstrip(".")) is not None, f"no module {mod}"


@pytest.mark.parametrize("page", ["README.md", "docs/guide.md", "docs/results/2026-12-16.md"])
def test_local_links_resolve(page):
    path = REPO / page
    if not path.is_file():
        pytest.skip(f"{page} is not in this checkout")
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", path.read_text(encoding="utf-8")):
        if "://" in target:
            continue
        resolved = (path.parent / target).resolve()
        rel = resolved.relative_to(REPO).as_posix() if resolved.is_relative_to(REPO) else target
        if rel in PENDING_PAGES:
            continue
        assert resolved.exists(), f"{page} links {target}, which does not exist"


def test_the_steering_bound_named_matches_the_config():
    steer_max = float(_conf("env", "f1tenth.yaml").steer_max)
    for text in DOCS:
        for found in re.findall(r"steer in\s+\[-([0-9.]+), ([0-9.]+)\] rad", text):
            assert float(found[0]) == float(found[1]) == steer_max, (found, steer_max)
