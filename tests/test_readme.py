"""The README stays true: its numbers agree with the configs, its commands name modules,
experiments and config options that exist, its links resolve, it uses no words that only
the developers know; its Python examples print what it says they print; every pointer of
a help text or setup.sh names a section that exists; every time quoted in the README, a
help text or setup.sh was measured (docs/results/timings.json); the guide's export lines
are what ``export`` prints."""
from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest
from omegaconf import OmegaConf

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text(encoding="utf-8")
FLAT = " ".join(README.split())  # phrases may wrap across lines
GUIDE = REPO / "docs" / "guide.md"
GLOSSARY = (REPO / "docs" / "glossary.md").read_text(encoding="utf-8")
DOCS = [README, GLOSSARY] + ([GUIDE.read_text(encoding="utf-8")] if GUIDE.is_file() else [])
FLAT_GLOSSARY = " ".join(GLOSSARY.split())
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
    FLAT = FLAT_GLOSSARY  # noqa: N806 - the glossary left the README for docs/glossary.md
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
            for opt in set(re.findall(rf"(?<![\w./(]){re.escape(group)}=([a-z_0-9]+)", text)):
                assert (CONF / group / f"{opt}.yaml").is_file(), f"{group}={opt} does not exist"


def test_every_module_named_exists():
    for text in DOCS:
        for mod in set(re.findall(r"python -m (torchrl_warmstart[\w.]*)", text)):
            assert importlib.util.find_spec(mod.rstrip(".")) is not None, f"no module {mod}"


@pytest.mark.parametrize("page", ["README.md", "docs/guide.md", "docs/glossary.md",
                                  "docs/results/2026-12-16.md", "docs/results/2026-12-17_readme.md"])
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


# ----------------------------------------------------------------------------- a front page
def test_the_readme_is_a_front_page():
    assert len(README.splitlines()) <= 150, "the README is the front page: move details to docs/"
    assert re.search(r"!\[[^\]]+\]\((docs/assets/[\w.-]+\.png)\)", README), "one figure"
    fig = re.search(r"!\[[^\]]+\]\((docs/assets/[\w.-]+\.png)\)", README).group(1)
    assert (REPO / fig).is_file(), fig
    head = README.split("## Quick start", 1)[0]
    assert "| start |" in head and "ms per step" in head  # the one results table, up front
    assert not re.search(r"\b20\d\d-\d\d-\d\d\b", README.replace("2026-12-17_", "")), \
        "dated measurements belong in docs/results"
    assert "WarmStartedMPC" in README and "pretrained:f1_cobyla" in README


def _python_blocks_and_outputs(text: str) -> tuple[str, str]:
    """The README's Python blocks (one script, in order) and the output blocks that follow
    "It prints" / "It adds" (concatenated)."""
    code = re.findall(r"```python\n(.*?)```", text, re.S)
    outputs = re.findall(r"It (?:prints|adds)[^\n]*:\n+```\n(.*?)```", text, re.S)
    return "\n".join(code), "".join(outputs)


def test_the_python_examples_print_what_the_readme_says(tmp_path, f1tenth_dir):
    """Runs every Python block of the README as one script (the second continues the
    first) and compares the printed lines with the README's, to the digit."""
    import subprocess
    import sys

    code, expected = _python_blocks_and_outputs(README)
    assert code and expected.count("\n") >= 3
    script = tmp_path / "readme_example.py"
    script.write_text(code)
    env = dict(__import__("os").environ, PYTHONPATH=str(REPO),
               TORCHRL_WARMSTART_TRACKS=str(f1tenth_dir))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         cwd=tmp_path, env=env, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout == expected, f"the README says\n{expected}\nthe examples print\n{out.stdout}"


# ----------------------------------------------------------------------------- pointers
#: "README.md: \"Quick start\"", "docs/guide.md \"Training\"", "README 'Tracks'"
_POINTER = re.compile(r"(README(?:\.md)?|docs/[\w/.-]+\.md)[:,]?\s+(?:section\s+)?"
                      r"\\?[\"'\u201c]([^\"'\u201d\\\n]{2,60})\\?[\"'\u201d]")


def _pointer_sources() -> list[Path]:
    return sorted([*(CONF / "hydra").rglob("*.yaml"), *CONF.rglob("*.yaml"),
                   REPO / "setup.sh", *(REPO / "torchrl_warmstart").rglob("*.py"),
                   REPO / "docs" / "config_notes.md"])


def _headings(page: Path) -> set[str]:
    text = page.read_text(encoding="utf-8")
    text = re.sub(r"```.*?```", "", text, flags=re.S)  # no "# comment" lines of code blocks
    return {h.strip() for h in re.findall(r"^#{1,6}\s+(.+?)\s*#*$", text, re.M)}


def pointers(text: str) -> list[tuple[str, str]]:
    """``(page, section)`` of every pointer in ``text``."""
    return [("README.md" if p.startswith("README") else p, sec) for p, sec in _POINTER.findall(text)]


def test_the_pointer_pattern_finds_the_old_stale_pointers():
    old = ("README.md: \"Training\". see README 'Tracks'; README.md: \"Reproducing the paper\"")
    assert pointers(old) == [("README.md", "Training"), ("README.md", "Tracks"),
                             ("README.md", "Reproducing the paper")]
    assert pointers('in python: README.md: \\"Quick start\\".') == [("README.md", "Quick start")]


def test_every_help_pointer_names_a_section_that_exists():
    found = 0
    for src in _pointer_sources():
        for page, section in pointers(src.read_text(encoding="utf-8")):
            target = REPO / page
            assert target.is_file(), f"{src.relative_to(REPO)} points at {page}, which does not exist"
            assert section in _headings(target), \
                f"{src.relative_to(REPO)} points at {page} \"{section}\": no such section"
            found += 1
    assert found >= 5  # train, frontier, reproduce, evaluate help, setup.sh, python -m torchrl_warmstart


def test_the_help_texts_and_setup_point_somewhere():
    for name in ("train", "frontier", "reproduce", "evaluate"):
        assert pointers((CONF / "hydra" / "help" / f"{name}.yaml").read_text()), name
    assert pointers((REPO / "setup.sh").read_text())


# ----------------------------------------------------------------------------- times
TIMINGS = json.loads((REPO / "docs" / "results" / "timings.json").read_text())
_TIME = re.compile(r"(?<![\w.])(\d+(?:\.\d+)?)\s?-?\s?(s|sec|seconds?|min|minutes?|h|hours?)\b")
_VAGUE = re.compile(r"\ba few (?:seconds|minutes|hours)\b|\bseveral minutes\b", re.I)
_UNIT_S = {"s": 1, "sec": 1, "second": 1, "seconds": 1, "min": 60, "minute": 60,
           "minutes": 60, "h": 3600, "hour": 3600, "hours": 3600}


def quoted_times(text: str) -> list[float]:
    """Seconds of every duration quoted in ``text`` ("about 1.5 min", "30-second").

    Examples:
        >>> quoted_times("takes about 1.5 min; the 30-second demo; 0.6 ms per step; 2 h")
        [90.0, 30.0, 7200.0]
    """
    return [float(v) * _UNIT_S[u] for v, u in _TIME.findall(text)]


def _leading_comment(path: Path) -> str:
    """The comment block a config file starts with (what it says it is and costs)."""
    lines = path.read_text().splitlines()
    head = [ln for ln in lines[:next((i for i, ln in enumerate(lines)
                                      if not ln.startswith("#")), len(lines))]]
    return "\n".join(head)


def _time_sources() -> dict[str, str]:
    """Every text that may quote how long something takes: the README, setup.sh, the
    commands' help (Hydra's templates and argparse's), the commands' docstrings, the header
    comments of the experiments and budgets, and conf/reproduce.yaml. A line that calls its
    time an estimate is not held to a measurement."""
    import ast

    from torchrl_warmstart.cli import COMMANDS, HYDRA_COMMANDS

    out = {"README.md": README, "setup.sh": (REPO / "setup.sh").read_text(),
           "conf/reproduce.yaml": (CONF / "reproduce.yaml").read_text()}
    for p in sorted((CONF / "hydra" / "help").glob("*.yaml")):
        out[str(p.relative_to(REPO))] = p.read_text()
    for group in ("exp", "budget"):
        for p in sorted((CONF / group).glob("*.yaml")):
            out[str(p.relative_to(REPO))] = _leading_comment(p)
    for name, module, _ in COMMANDS:
        origin = importlib.util.find_spec(module).origin
        out[f"{module} docstring"] = ast.get_docstring(ast.parse(Path(origin).read_text())) or ""
        if name not in HYDRA_COMMANDS:
            out[f"{module} --help"] = importlib.import_module(module).build_parser().format_help()
    return {k: "\n".join(ln for ln in v.splitlines() if "estimated" not in ln)
            for k, v in out.items()}


#: what a quoted time times, by the words before it (the nearest one wins); each entry of
#: timings.json names its subject
SUBJECTS = {
    "setup": r"setup\.sh|set-up",
    "main_job": r"f1_cobyla|COBYLA domain|run directory|zero-shot on the other 7|main job",
    "tests": r"pytest|test suite",
    "demo": r"pretrained|Progress bars|demo",
    "python_example": r"It prints|It adds|Python example",
    "smoke": r"smoke|whole pipeline",
    "expert_data": r"collection|expert data",
    "help": r"--help",
}
_SUBJECT = re.compile("|".join(f"(?P<{k}>{v})" for k, v in SUBJECTS.items()))


def quoted_subjects(text: str) -> list[tuple[str | None, float]]:
    """``(subject, seconds)`` of every duration quoted in ``text``: the subject is the one
    whose words come last in the 250 characters before the quote (``None``: no words).

    Examples:
        >>> quoted_subjects("`setup.sh` (about 1.5 min) ends; the smoke run takes 40 s")
        [('setup', 90.0), ('smoke', 40.0)]
    """
    out = []
    for m in _TIME.finditer(text):
        hits = list(_SUBJECT.finditer(text, max(0, m.start() - 250), m.start()))
        subject = hits[-1].lastgroup if hits else None
        out.append((subject, float(m.group(1)) * _UNIT_S[m.group(2)]))
    return out


def _backed(subject: str | None, seconds: float) -> bool:
    return any(v["subject"] == subject and v["seconds"] / 1.5 <= seconds <= v["seconds"] * 1.5
               for k, v in TIMINGS.items() if not k.startswith("_"))


def test_the_recorded_measurements_are_sane():
    values = {k: v for k, v in TIMINGS.items() if not k.startswith("_")}
    assert {"setup_fresh_clone", "main_job_fresh_clone", "first_expert_collection", "smoke",
            "pretrained_demo"} <= set(values)
    for k, v in values.items():
        assert v["seconds"] > 0 and re.fullmatch(r"\d{4}-\d\d-\d\d", v["measured"]), k
        assert v["subject"] in SUBJECTS, (k, v["subject"])


def test_every_time_quoted_was_measured():
    """A quoted time must be within a factor 1.5 of a recorded measurement of the same
    thing: "13 min" for a 71 s collection or "~3 min" for a 40 s smoke run fails (even
    though the main job takes 3 min), and so does "a few minutes"."""
    for name, text in _time_sources().items():
        assert not _VAGUE.search(text), f"{name}: {_VAGUE.search(text).group(0)!r}: measure it or drop it"
        for subject, t in quoted_subjects(text):
            assert subject is not None, \
                f"{name} quotes {t:g} s without saying what it times (words of SUBJECTS before it)"
            assert _backed(subject, t), \
                f"{name} quotes {t:g} s for {subject}, which no measurement in docs/results/timings.json backs"


def test_stale_times_would_be_caught():
    for stale in ("a first collection adds about 13 min", "whole pipeline, ~3 min",
                  "zero-shot on the other 7 (~1 h, 2 cores)", "`setup.sh` (about 7 min)"):
        [(subject, t)] = quoted_subjects(stale)
        assert subject is not None and not _backed(subject, t), stale
