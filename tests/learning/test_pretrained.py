"""The pretrained warm starts that ship in assets/policies: they load by name, reproduce the
guess recorded in their model card, fit their problem's env, and bad names fail clearly."""
from __future__ import annotations

import json
import shutil

import pytest
import torch
from tensordict import TensorDict

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.learning.checkpoint import load_policy
from torchrl_warmstart.learning.pretrained import (list_pretrained, pretrained_card,
                                                   reference_input,
                                                   pretrained_dir, publish_pretrained,
                                                   resolve_checkpoint)

SHIPPED = {"f1_cobyla": "path_tracking", "nav_mppi": "navigation",
           "nav_mppi_residual": "navigation"}


def test_both_domains_ship_a_policy():
    assert set(SHIPPED) <= set(list_pretrained())


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_pretrained_policy_reproduces_its_card(name):
    card = pretrained_card(name)
    assert card["problem"] == SHIPPED[name]
    # f1_cobyla ships the cost-objective run (issue 19), nav_mppi the paper's full method,
    # nav_mppi_residual the residual BC policy (issue 26: its seed chosen on the train maps)
    assert card["ablation"] in ("full", "cost", "no_rl") and card["seed"] in (0, 1, 2)
    assert card["config_hash"] and card["versions"]["torch"] and card["expert_data"]["num_pairs"] > 0
    assert resolve_checkpoint(f"pretrained:{name}").stat().st_size < 1_000_000  # a few 100 KB
    policy = load_policy(f"pretrained:{name}")
    ref = card["reference"]
    obs = torch.tensor(ref["observation"], dtype=torch.float32)
    with torch.no_grad():
        guess = policy(reference_input(policy, obs))["action"]
    want = torch.tensor(ref["guess"], dtype=torch.float32)
    assert guess.shape == want.shape == (card["architecture"]["horizon"],
                                         len(card["architecture"]["action_high"]))
    torch.testing.assert_close(guess, want, atol=1e-5, rtol=1e-5)
    high = torch.tensor(card["architecture"]["action_high"])
    assert (guess.abs() <= high + 1e-6).all()
    # the guess depends on the observation (not a constant output)
    with torch.no_grad():
        other = policy(reference_input(policy, obs.flip(0)))["action"]
    assert not torch.allclose(other, guess)


@pytest.mark.parametrize("name,env,solver", [("f1_cobyla", "f1tenth", "cobyla"),
                                             ("nav_mppi", "nav", "mppi"),
                                             ("nav_mppi_residual", "nav", "mppi")])
def test_pretrained_policy_fits_its_problem_env(name, env, solver):
    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.problems import make_problem

    problem = make_problem(load_group("env", env), load_group("solver", solver))
    scene = "generated_0" if env == "f1tenth" else problem.scene_names("train")[0]
    probe = problem.make_env(problem.load_scenes([scene]), seed=0)
    policy = load_policy(f"pretrained:{name}")
    td = policy(probe.reset())
    assert td["action"].shape == probe.action_spec.shape
    assert probe.action_spec.is_in(td["action"].detach())


def test_unknown_pretrained_name_lists_the_shipped_ones():
    with pytest.raises(ConfigError, match="pretrained:f1_cobyla"):
        load_policy("pretrained:f1_cobyl")


def test_evaluate_refuses_a_policy_of_another_problem():
    from torchrl_warmstart.evaluate import validate_evaluation
    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.problems import make_problem

    problem = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))
    with pytest.raises(ConfigError, match="trained for the navigation problem"):
        validate_evaluation({"tracks": ["generated_0"], "methods": ["learned"], "caps": [10],
                             "seeds": [0], "checkpoint": "pretrained:nav_mppi",
                             "max_steps": 5}, problem)


def test_publish_writes_policy_and_card_from_a_run(tmp_path):
    """Publishing copies a run's policy (checksum intact) and describes it; a run without a
    policy is refused with the reason."""
    src = resolve_checkpoint("pretrained:f1_cobyla")
    run = tmp_path / "run"
    run.mkdir()
    with pytest.raises(FileNotFoundError, match="not a finished training run"):
        publish_pretrained(run, "mine", root=tmp_path / "policies")
    shutil.copyfile(src, run / "policy.pt")
    (run / "meta.json").write_text(json.dumps({"config_hash": "abc", "seed": 3,
                                               "versions": {"torch": torch.__version__}}))
    out = publish_pretrained(run, "mine", root=tmp_path / "policies",
                             evaluation={"laps": "1/1"})
    card = json.loads((out / "card.json").read_text())
    assert card["config_hash"] == "abc" and card["evaluation"] == {"laps": "1/1"}
    assert card["usage"].endswith("pretrained:mine")
    assert list_pretrained(tmp_path / "policies") == ["mine"]
    assert (out / "policy.pt").read_bytes() == src.read_bytes()


def test_export_takes_a_pretrained_name(tmp_path):
    from torchrl_warmstart.export import export_policy

    out = export_policy("pretrained:f1_cobyla", tmp_path / "p.ts", "torchscript")
    scripted = torch.jit.load(str(out))
    card = pretrained_card("f1_cobyla")
    obs = torch.tensor(card["reference"]["observation"], dtype=torch.float32)[None]
    torch.testing.assert_close(scripted(obs)[0], torch.tensor(card["reference"]["guess"]),
                               atol=1e-5, rtol=1e-5)


def _card_solver_today(card):
    from omegaconf import OmegaConf

    from torchrl_warmstart.config import load_group

    return OmegaConf.to_container(load_group("solver", card["evaluation"]["solver"]["name"]),
                                  resolve=True)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_card_numbers_are_measured_under_todays_default_solver(name):
    ev = pretrained_card(name)["evaluation"]
    assert ev["rule"] and ev["rows"] and ev["command"]
    from torchrl_warmstart.learning.pretrained import card_solver

    assert card_solver(pretrained_card(name)) == _card_solver_today(pretrained_card(name)), (
        f"a solver default changed since {name}'s card was measured: re-measure it with its "
        f"command ({ev['command']}) and `python -m torchrl_warmstart.learning.pretrained "
        f"recard {name} OUTPUT_DIR --command ...`")


def _evaluate_card_rows(tmp_path, name, track, methods):
    from torchrl_warmstart.evaluate import evaluate
    from torchrl_warmstart.infra.run_info import cpu_signature

    card = pretrained_card(name)
    ev = card["evaluation"]
    env = card["config"]["env"]
    cfg = {"env": env, "solver": ev["solver"], "tracks": [track], "methods": list(methods),
           "caps": [100], "seeds": list(ev["seeds"]), "checkpoint": f"pretrained:{name}",
           "max_steps": ev["max_steps"], "progress_bar": False, "save_records": False,
           "verdict": False}
    got = {a["method"]: a for a in evaluate(cfg, tmp_path)["aggregate"]}
    want = {r["method"]: r for r in ev["rows"] if r["scene"] == track and r["cap"] == 100}
    same_cpu = {k: cpu_signature()[k] for k in ("cpu_model", "cpu_features")} == ev["cpu"]
    for m in methods:
        assert got[m]["laps_completed"] == want[m]["laps_completed"], m
        for key in ("n_evals_mean", "xte_abs_mean"):
            if same_cpu:  # counts are exact on one CPU signature (the card keeps 4 decimals)
                assert round(got[m][key], 4) == want[m][key], (m, key)
            else:
                assert got[m][key] == pytest.approx(want[m][key], rel=0.05), (m, key)
    return got, want


def test_a_card_row_is_what_evaluate_gives_today(tmp_path):
    # the shortest lap of the card (IMS), the learned start: one full lap under the default
    got, want = _evaluate_card_rows(tmp_path, "f1_cobyla", "IMS", ["learned"])
    assert want["learned"]["n_evals_mean"] < 60  # a real row, not a placeholder


@pytest.mark.slow
def test_the_card_rows_of_nuerburgring_are_what_evaluate_gives_today(tmp_path):
    got, want = _evaluate_card_rows(tmp_path, "f1_cobyla", "Nuerburgring",
                                    ["learned", "previous", "zeros"])
    assert want["learned"]["n_evals_mean"] < want["previous"]["n_evals_mean"]
