"""Issue 29 items 5, 7 and 8: values that change the result, late failures and tracebacks
are refused at start-up, before any work, as one ``error:`` line (exit 2) naming the key
or the file and the fix."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_warmstart.config import load_group
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.train import run_training

REPO = Path(__file__).resolve().parents[1]
CONF = str(REPO / "conf")


def _compose(name, *overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return compose(name, overrides=list(overrides))


def _train_cfg(tmp_path, *overrides):
    return _compose("train", "+exp=smoke", "progress_bar=false", f"data.dir={tmp_path / 'data'}",
                    *overrides)


def _no_work(tmp_path, run):
    assert not (tmp_path / "data").exists() and not (run / "run_state.json").exists()


def _eval_cfg(**kw):
    c = {"env": OmegaConf.to_container(load_group("env", "f1tenth")),
         "solver": OmegaConf.to_container(load_group("solver", "cobyla")),
         "tracks": ["generated_0"], "methods": ["zeros"], "caps": [20], "seeds": [0],
         "checkpoint": None, "max_steps": 3, "n_jobs": 1, "progress_bar": False}
    c.update(kw)
    return c


def _cli(module, *args, cwd=REPO, timeout=300):
    return subprocess.run([sys.executable, "-m", f"torchrl_warmstart.{module}", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=timeout,
                          env=dict(os.environ, PYTHONPATH=str(REPO)))


def _one_error_line(res, *needles):
    """Exit 2, no traceback, one ``error:`` line on stderr containing every needle."""
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert "Traceback" not in res.stderr, res.stderr[-2000:]
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, res.stderr[-2000:]
    for n in needles:
        assert n in errors[0], (n, errors[0])
    return errors[0]


# ----------------------------------------------------------------------------- item 5: train
@pytest.mark.parametrize("override, match", [
    ("solver.stop.f_target=nan", r"solver\.stop\.f_target=nan .*finite"),
    ("solver.stop.f_target=inf", r"solver\.stop\.f_target=inf .*finite"),
    ("solver.stop.f_target=-1", r"solver\.stop\.f_target=-1.* must be >= 0"),
    ("solver/stop=stall solver.stop.rel_tol=nan", r"solver\.stop\.rel_tol=nan"),
    ("solver/stop=paper solver.stop.threshold=nan", r"solver\.stop\.threshold=nan"),
    ("data.lock_timeout_s=-5", r"data\.lock_timeout_s=-5(\.0)? must be >= 0"),
    ("solver.portfolio_guard=0.1", r"portfolio_guard=0\.1 is set but solver\.portfolio"),
    ("ablation=no_rl loss.actor_objective=cost", r"ablation=no_rl does no fine-tuning"),
    ("ablation=self_supervised loss.dagger=true", r"self_supervised uses no expert labels.*"
                                                  r"loss\.dagger=true"),
    # item 7: refused at start, not after expert data and cloning / the previous lap
    ("ablation=cost loss.cost_transform=ratio", r"cost_transform=ratio needs the expert's"),
    ("solver/stop=converge solver.stop.rhobeg_by_start.zeros=-1",
     r"rhobeg_by_start\.zeros=-1 must be a number >= solver\.stop\.rhoend"),
    # item 8
    ("solver/stop=converge solver.stop.rhobeg_by_start.zeros=abc",
     r"rhobeg_by_start\.zeros='abc'"),
    # issue 28 C: the map is keyed by the registry's start names (a misspelt one did nothing)
    ("solver/stop=converge +solver.stop.rhobeg_by_start.previus=0.02",
     r"rhobeg_by_start\.previus: 'previus' is not a start name"),
])
def test_values_that_change_the_result_are_refused_before_any_work(tmp_path, override, match):
    run = tmp_path / "run"
    with pytest.raises(ConfigError, match=match):
        run_training(_train_cfg(tmp_path, *override.split()), run)
    _no_work(tmp_path, run)


def test_the_shipped_stop_rules_and_ablations_still_pass():
    from torchrl_warmstart.infra.config_checks import check_ablation
    from torchrl_warmstart.mpc.stop import make_stop_rule

    for f in sorted((REPO / "conf" / "solver" / "stop").glob("*.yaml")):
        cfg = OmegaConf.to_container(OmegaConf.load(f))
        make_stop_rule(cfg)
    for f in sorted((REPO / "conf" / "ablation").glob("*.yaml")):
        check_ablation(_compose("train", "+exp=smoke", f"ablation={f.stem}"))


# ----------------------------------------------------------------------------- item 5: evaluate
@pytest.mark.parametrize("caps", [[1.5], [20, 2.5]])
def test_fractional_caps_are_refused_not_truncated(tmp_path, caps):
    from torchrl_warmstart.evaluate import evaluate

    with pytest.raises(ConfigError, match=r"caps=.*not integers.*would run as"):
        evaluate(_eval_cfg(caps=caps), tmp_path / "o")
    assert not (tmp_path / "o").exists()


def test_a_portfolio_on_the_classical_starts_is_said_in_the_summary(tmp_path, caplog):
    from torchrl_warmstart.evaluate import evaluate

    solver = OmegaConf.to_container(load_group("solver", "cobyla"))
    solver["portfolio"] = ["guess", "previous"]
    with caplog.at_level("WARNING"):
        summary = evaluate(_eval_cfg(solver=solver, max_steps=2), tmp_path / "o")
    note = "solver.portfolio=[guess, previous] applies to every method's solver"
    assert note in summary["notes"][0] and "zeros = best of zeros/previous" in summary["notes"][0]
    assert note in json.loads((tmp_path / "o" / "summary.json").read_text())["notes"][0]
    assert note in (tmp_path / "o" / "summary.md").read_text()
    assert note in caplog.text
    plain = evaluate(_eval_cfg(max_steps=2), tmp_path / "plain")
    assert "notes" not in plain


# ----------------------------------------------------------------------------- item 5: export
def test_export_refuses_an_out_suffix_of_the_other_format(tmp_path, capsys):
    import torch

    from torchrl_warmstart.export import main
    from torchrl_warmstart.learning.checkpoint import save_checkpoint
    from torchrl_warmstart.learning.policy import make_policy

    ckpt = save_checkpoint(tmp_path / "p.pt", make_policy(25, 25, torch.tensor([1.2, 5.0]),
                                                          hidden=(8,)))
    assert main([str(ckpt), "--format", "torchscript", "--out", str(tmp_path / "x.onnx")]) == 2
    err = capsys.readouterr().err
    assert "x.onnx" in err and "--format onnx" in err and not (tmp_path / "x.onnx").exists()
    assert main([str(ckpt), "--out", str(tmp_path / "y.ts")]) == 2
    assert "--format torchscript" in capsys.readouterr().err


# ----------------------------------------------------------------------------- item 5: tracks
def _write_track(path, xy, w=1.1):
    rows = [f"{x}, {y}, {w}, {w}" for x, y in xy]
    path.write_text("# x_m, y_m, w_tr_right_m, w_tr_left_m\n" + "\n".join(rows) + "\n")
    return path


def test_a_there_and_back_track_of_zero_area_is_refused(tmp_path):
    from torchrl_warmstart.problems.path_tracking.tracks.io import TrackFormatError, load_track

    out = np.linspace(0.0, 100.0, 250, endpoint=False)
    back = np.linspace(100.0, 0.0, 250, endpoint=False)
    xy = np.c_[np.r_[out, back], np.zeros(500)]
    xy[250:, 1] += 1e-6  # numerically distinct waypoints, the same line
    f = _write_track(tmp_path / "line_centerline.csv", xy)
    with pytest.raises(TrackFormatError, match=r"line_centerline\.csv.*encloses"):
        load_track(f)
    assert issubclass(TrackFormatError, ConfigError)  # the CLI prints one line
    th = np.linspace(0, 2 * np.pi, 400, endpoint=False)  # a long thin oval still loads
    oval = np.c_[90 * np.cos(th), 6 * np.sin(th)]
    assert load_track(_write_track(tmp_path / "oval_centerline.csv", oval)).name == "oval"


def test_the_shipped_tracks_still_load():
    from torchrl_warmstart.problems.path_tracking.tracks.io import load_track

    for f in sorted((REPO / "assets" / "tracks").glob("*_centerline.csv")):
        load_track(f)


# ----------------------------------------------------------------------------- plug-ins (5, 8)
_PLUGINS = {
    "exits": "import sys\nsys.exit(0)\n",
    "raises": "raise RuntimeError('boom at import')\n",
    "syntax": "def broken(:\n",
    "abstract": "from torchrl_warmstart.problems.base import Problem\n"
                "class P(Problem):\n    name = 'p'\n",
    "ctor": "from torchrl_warmstart.problems.path_tracking.problem import PathTrackingProblem\n"
            "class P(PathTrackingProblem):\n"
            "    def __init__(self, *a, **k):\n        raise RuntimeError('ctor says no')\n",
}


@pytest.mark.parametrize("kind, match", [
    ("exits", r"env\.name='plug_exits:P'.*sys\.exit\(0\)"),
    ("raises", r"env\.name='plug_raises:P'.*RuntimeError: boom at import"),
    ("syntax", r"env\.name='plug_syntax:P'.*SyntaxError.*plug_syntax\.py"),
    ("abstract", r"env\.name='plug_abstract:P'.*abstract"),
    ("ctor", r"env\.name='plug_ctor:P'.*RuntimeError: ctor says no"),
])
def test_a_broken_plug_in_is_one_line_naming_env_name(tmp_path, monkeypatch, kind, match):
    from torchrl_warmstart.problems import make_problem

    (tmp_path / f"plug_{kind}.py").write_text(_PLUGINS[kind])
    monkeypatch.syspath_prepend(str(tmp_path))
    env = dict(load_group("env", "f1tenth"), name=f"plug_{kind}:P")
    with pytest.raises(ConfigError, match=match):
        make_problem(env, load_group("solver", "cobyla"))


def test_a_plug_in_that_exits_at_import_is_an_error_on_the_command_line(tmp_path):
    (tmp_path / "plug_exits.py").write_text(_PLUGINS["exits"])
    res = subprocess.run([sys.executable, "-m", "torchrl_warmstart.evaluate",
                          "env.name=plug_exits:P", "tracks=[generated_0]", "caps=[20]",
                          "seeds=[0]", "max_steps=2", f"output_dir={tmp_path / 'o'}"],
                         capture_output=True, text=True, cwd=REPO, timeout=300,
                         env=dict(os.environ, PYTHONPATH=f"{REPO}{os.pathsep}{tmp_path}"))
    _one_error_line(res, "env.name='plug_exits:P'", "sys.exit(0)")
    assert not any((tmp_path / "o").glob("*"))


# ----------------------------------------------------------------------------- item 8: checkpoints
def _checkpoint(tmp_path):
    import torch

    from torchrl_warmstart.learning.checkpoint import save_checkpoint
    from torchrl_warmstart.learning.policy import make_policy

    return save_checkpoint(tmp_path / "policy.pt",
                           make_policy(25, 25, torch.tensor([1.2, 5.0]), hidden=(8,)))


def test_200_damaged_checkpoints_are_refused_never_a_traceback(tmp_path):
    from torchrl_warmstart.learning.checkpoint import CheckpointError, load_policy

    good = _checkpoint(tmp_path).read_bytes()
    rng = np.random.default_rng(0)
    f = tmp_path / "bad.pt"
    loaded = 0
    for i in range(200):
        kind = i % 4
        if kind == 0:  # random bytes, some starting like a zip
            data = (b"PK\x03\x04" if i % 8 == 0 else b"") + rng.bytes(int(rng.integers(0, 4000)))
        elif kind == 1:  # truncated
            data = good[:int(rng.integers(0, len(good)))]
        elif kind == 2:  # a few bytes flipped
            b = bytearray(good)
            for j in rng.integers(0, len(b), size=int(rng.integers(1, 6))):
                b[j] ^= int(rng.integers(1, 256))
            data = bytes(b)
        else:  # a valid prefix followed by garbage
            cut = int(rng.integers(0, len(good)))
            data = good[:cut] + rng.bytes(len(good) - cut)
        f.write_bytes(data)
        try:
            load_policy(f)
            loaded += 1  # damage in padding or the unread tail: the checksum still holds
            assert kind in (2, 3), f"case {i} ({kind}) loaded"
        except CheckpointError as err:
            assert str(f) in str(err) and "python -m torchrl_warmstart.train" in str(err)
    assert loaded < 50


def test_a_nan_weight_checkpoint_is_a_config_error_in_evaluate(tmp_path):
    import torch

    from torchrl_warmstart.evaluate import evaluate
    from torchrl_warmstart.learning.checkpoint import save_checkpoint
    from torchrl_warmstart.learning.policy import make_policy

    policy = make_policy(25, 25, torch.tensor([1.2, 5.0]), hidden=(8,))
    with torch.no_grad():
        next(policy.module.parameters())[0, 0] = float("nan")
    f = save_checkpoint(tmp_path / "nan.pt", policy)
    with pytest.raises(ConfigError, match=r"nan\.pt has non-finite"):
        evaluate(_eval_cfg(methods=["learned"], checkpoint=str(f)), tmp_path / "o")
    assert not (tmp_path / "o").exists()


def test_evaluate_with_a_truncated_checkpoint_is_one_error_line(tmp_path):
    f = tmp_path / "policy.pt"
    f.write_bytes(_checkpoint(tmp_path).read_bytes()[:700])
    res = _cli("evaluate", "warmstart=learned", f"checkpoint={f}", "tracks=[generated_0]",
               "caps=[20]", "seeds=[0]", "max_steps=2", f"output_dir={tmp_path / 'o'}")
    _one_error_line(res, str(f), "corrupt", "python -m torchrl_warmstart.train")
    assert not any((tmp_path / "o").glob("*"))  # Hydra made it; nothing was written


# ----------------------------------------------------------------------------- item 8: expert cache
def _expert_dir(tmp_path, *overrides):
    from torchrl_warmstart.config import validate_structure
    from torchrl_warmstart.train import _data_dir, validate_config

    cfg = _train_cfg(tmp_path, *overrides)
    c = validate_structure(cfg)
    return cfg, _data_dir(c, validate_config(c))


@pytest.mark.parametrize("name", ["manifest.json", "collection_time.json"])
def test_a_truncated_file_in_the_expert_cache_is_refused_naming_it(tmp_path, name):
    cfg, data = _expert_dir(tmp_path)
    data.mkdir(parents=True)
    (data / name).write_text('{"config": {"scenes": ["gen')  # cut mid-write (an old copy)
    with pytest.raises(ConfigError, match=rf"{name}.*unreadable.*delete {data}"):
        run_training(cfg, tmp_path / "run")
    assert not list(data.glob("shard_*.pt"))  # refused before collecting


def test_lock_timeout_zero_while_another_run_collects_is_one_line(tmp_path, capsys):
    from torchrl_warmstart.infra.locking import DirectoryLock, DirectoryLockedError
    from torchrl_warmstart.infra.run_dirs import cli_errors
    from torchrl_warmstart.learning.expert import LOCK_FILE

    cfg, data = _expert_dir(tmp_path, "data.lock_timeout_s=0")
    data.mkdir(parents=True)
    with DirectoryLock(data, LOCK_FILE, what="another run", timeout_s=0):
        with pytest.raises(DirectoryLockedError, match=rf"{data} is locked by"):
            run_training(cfg, tmp_path / "run")
        with pytest.raises(SystemExit) as info:
            cli_errors(lambda cfg: run_training(cfg, tmp_path / "run2"))(cfg)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "wait for it" in err


# ----------------------------------------------------------------------------- item 8: value head
@pytest.mark.parametrize("damage", ["truncated", "random"])
def test_a_damaged_value_head_is_refused_at_start(tmp_path, damage):
    from torchrl_warmstart.evaluate import evaluate

    good = (REPO / "assets" / "value_heads" / "f1_cobyla_q80.pt").read_bytes()
    head = tmp_path / "head.pt"
    head.write_bytes(good[: len(good) // 2] if damage == "truncated"
                     else np.random.default_rng(1).bytes(2000))
    solver = OmegaConf.to_container(load_group("solver", "cobyla"))
    solver["stop"] = {"rule": "near_target", "rel_tol": 0.25, "abs_tol": 0.05,
                      "value_head": str(head)}
    with pytest.raises(ConfigError, match=rf"value head {head} is corrupt.*fit_value_head"):
        evaluate(_eval_cfg(solver=solver), tmp_path / "o")
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- item 8: bad tracks
def test_a_bad_track_file_is_a_config_error_naming_the_file(tmp_path):
    from torchrl_warmstart.evaluate import evaluate

    (tmp_path / "tracks").mkdir()
    bad = tmp_path / "tracks" / "broken_centerline.csv"
    bad.write_text("# x_m, y_m, w_tr_right_m, w_tr_left_m\n1, 2, 3\n")
    env = OmegaConf.to_container(load_group("env", "f1tenth"))
    env["track_dir"] = str(tmp_path / "tracks")
    with pytest.raises(ConfigError, match=r"broken_centerline\.csv:2: expected 4"):
        evaluate(_eval_cfg(env=env, tracks=["broken"]), tmp_path / "o")


# ----------------------------------------------------------------------------- item 8: devices
@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="needs a CPU-only torch")
@pytest.mark.parametrize("device", ["cuda", "cuda:1"])
def test_solver_device_cuda_without_cuda_is_refused_naming_auto(device):
    from torchrl_warmstart.problems import make_problem

    solver = dict(load_group("solver", "mppi"), device=device)
    with pytest.raises(ConfigError, match=rf"device='{device}'.*device=auto.*device=cpu"):
        make_problem(load_group("env", "nav"), solver, load_group("expert", "mppi"))


# ----------------------------------------------------------------------------- item 8: run dirs
def test_a_run_dir_under_a_file_is_one_line_before_hydra_makes_it(tmp_path):
    (tmp_path / "afile").write_text("x")
    res = _cli("train", "+exp=smoke", f"hydra.run.dir={tmp_path / 'afile' / 'run'}",
               f"data.dir={tmp_path / 'data'}")
    _one_error_line(res, "hydra.run.dir=", "is a file, not a directory")
    assert (tmp_path / "afile").read_text() == "x" and not (tmp_path / "data").exists()


@pytest.mark.parametrize("mode, key", [("run", "output_dir"), ("sweep", "hydra.sweep.dir")])
def test_a_read_only_output_dir_is_one_line_before_hydra_makes_it(tmp_path, monkeypatch, capsys,
                                                                 mode, key):
    from torchrl_warmstart.infra.cli import OutputPreflight

    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, m: False if Path(p) == ro else real(p, m))
    out = str(ro / "out")
    cfg = OmegaConf.create({"output_dir": out, "hydra": {"run": {"dir": out},
                                                         "sweep": {"dir": out}}})
    with pytest.raises(SystemExit) as info:
        getattr(OutputPreflight(), f"on_{'multi' if mode == 'sweep' else ''}run_start")(cfg)
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.count("\n") == 1
    assert err.startswith(f"error: {key}=") and "is not writable" in err
    assert not (ro / "out").exists()


def test_a_read_only_run_dir_is_refused_by_train_before_any_work(tmp_path, monkeypatch):
    run = tmp_path / "run"
    run.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, m: False if Path(p) == run else real(p, m))
    with pytest.raises(ConfigError, match=r"is not writable"):
        run_training(_train_cfg(tmp_path), run)
    _no_work(tmp_path, run)


def test_os_errors_name_the_file_and_the_fix(capsys):
    import errno

    from torchrl_warmstart.infra.run_dirs import cli_errors

    def write():
        raise PermissionError(errno.EACCES, "Permission denied", "/runs/x/policy.pt")

    with pytest.raises(SystemExit):
        cli_errors(write)()
    assert capsys.readouterr().err == ("error: Permission denied: /runs/x/policy.pt (make it "
                                       "writable or choose another output location)\n")


# ----------------------------------------------------------------------------- fit_value_head (7, 8)
@pytest.mark.parametrize("argv, needle", [
    (["--quantile", "2"], "--quantile"), (["--quantile", "1"], "--quantile"),
    (["--states", "0"], "--states"), (["--epochs", "0"], "--epochs"),
])
def test_fit_value_head_refuses_bad_numbers_before_labels(tmp_path, monkeypatch, capsys, argv,
                                                          needle):
    from torchrl_warmstart import fit_value_head

    monkeypatch.setattr("torchrl_warmstart.problems.path_tracking.value.collect_value_data",
                        lambda *a, **k: pytest.fail("labels were collected"))
    with pytest.raises(SystemExit) as info:
        fit_value_head.main(["--out", str(tmp_path / "h.pt"), *argv])
    assert info.value.code == 2 and needle in capsys.readouterr().err


@pytest.mark.parametrize("tracks, needle", [
    (["Zandvoort", "Nuerburgring"], "zero-shot tracks"), (["nuerburgring"], "zero-shot tracks"),
    (["no_such_track"], "no_such_track"),
])
def test_fit_value_head_refuses_tracks_in_one_error_line(tmp_path, monkeypatch, capsys, tracks,
                                                         needle):
    from torchrl_warmstart import fit_value_head

    monkeypatch.setattr("torchrl_warmstart.problems.path_tracking.value.collect_value_data",
                        lambda *a, **k: pytest.fail("labels were collected"))
    assert fit_value_head.main(["--out", str(tmp_path / "h.pt"), "--tracks", *tracks]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and needle in err
    assert not (tmp_path / "h.pt").exists()


# ----------------------------------------------------------------------------- issue 28 B
_NO_CODEC = ("from torchrl_warmstart.problems.path_tracking.problem import PathTrackingProblem\n"
             "class P(PathTrackingProblem):\n    query_codec = None\n")


@pytest.mark.parametrize("ablation", ["cost", "self_supervised"])
def test_the_plan_cost_an_ablation_needs_is_checked_before_any_work(tmp_path, monkeypatch,
                                                                    ablation):
    """Once a NotImplementedError after expert data and cloning (the fine-tuning env's
    query recorder asked for query_spec); now refused before the first shard."""
    (tmp_path / "plug_nocodec.py").write_text(_NO_CODEC)
    monkeypatch.syspath_prepend(str(tmp_path))
    run = tmp_path / "run"
    cfg = _train_cfg(tmp_path, f"ablation={ablation}", "env.name=plug_nocodec:P")
    with pytest.raises(ConfigError, match=rf"ablation={ablation} trains the guess on the "
                                          r"solver's plan cost.*does not describe its MPC "
                                          r"queries.*query_codec.*ablation=full"):
        run_training(cfg, run)
    _no_work(tmp_path, run)


def test_the_shipped_problems_pass_the_plan_cost_check(caplog):
    from torchrl_warmstart.config.finetune_builders import check_finetune_capabilities
    from torchrl_warmstart.problems import make_problem

    for exp in ("smoke", "pendulum_smoke"):
        c = OmegaConf.to_container(_compose("train", f"+exp={exp}", "ablation=cost",
                                            "data.dir=/nonexistent"), resolve=False)
        problem = make_problem(c["env"], c["solver"], c["expert"])
        with caplog.at_level("WARNING"):
            check_finetune_capabilities(c, problem)
    assert "slow path" not in caplog.text  # both plan costs are batched


def test_a_plan_cost_without_assess_batch_is_logged_once_with_its_cost(caplog):
    from torchrl_warmstart.mpc import plan_cost as pc
    from torchrl_warmstart.problems import make_problem

    p = make_problem(load_group("env", "pendulum"), load_group("solver", "pendulum_mppi"))
    solver = p.make_solver()

    class RowModel:  # the pendulum's model without its batched path
        def __init__(self, model):
            self._m = model

        def __getattr__(self, name):
            if name == "assess_batch":
                raise AttributeError(name)
            return getattr(self._m, name)

    solver.model = RowModel(solver.model)
    pc._LOGGED_SLOW.discard("RowModel")
    with caplog.at_level("WARNING"):
        cost = pc.MPPIPlanCost(solver, p.decode_query)
        pc.MPPIPlanCost(solver, p.decode_query)
    assert not cost.is_batched and pc.slow_path_of(cost) is not None
    lines = [r for r in caplog.records if "RowModel has no assess_batch" in r.getMessage()]
    assert len(lines) == 1 and "B sequential rollouts" in lines[0].getMessage()
    assert pc.slow_path_of(pc.MPPIPlanCost(p.make_solver(), p.decode_query)) is None


_NO_PORTFOLIO = (
    "from torchrl_warmstart.mpc.mppi import MPPISolver\n"
    "from torchrl_warmstart.problems.pendulum.problem import PendulumProblem\n"
    "from torchrl_warmstart.problems.state_space.model import StateSpaceMPPIModel\n"
    "class P(PendulumProblem):\n"
    "    def make_solver(self, budget=None, seed=None, **overrides):  # no with_portfolio\n"
    "        s = {**self.solver_cfg, **overrides}\n"
    "        return MPPISolver(StateSpaceMPPIModel(self.callables(), self.cost_terms),\n"
    "                          u_max=self.u_max(), horizon=int(s['horizon']),\n"
    "                          num_samples=int(budget or s['num_samples']),\n"
    "                          noise_sigma=list(s['noise_sigma']), seed=seed)\n")


def test_a_portfolio_works_when_make_solver_does_not_wrap_it(tmp_path, monkeypatch):
    from torchrl_warmstart.mpc.portfolio import PortfolioSolver
    from torchrl_warmstart.problems import make_problem
    from torchrl_warmstart.problems.base import holds_portfolio

    (tmp_path / "plug_noportfolio.py").write_text(_NO_PORTFOLIO)
    monkeypatch.syspath_prepend(str(tmp_path))
    env = dict(load_group("env", "pendulum"), name="plug_noportfolio:P")
    solver = dict(load_group("solver", "pendulum_mppi"), portfolio=["guess", "zeros"])
    p = make_problem(env, solver)
    s = p.make_solver(budget=16)
    assert isinstance(s, PortfolioSolver) and s.candidates == ("guess", "zeros")
    assert not holds_portfolio(p.make_solver(portfolio=None))  # the expert / plan cost: none
    # the built-in problems wrap it themselves: not twice
    builtin = make_problem(load_group("env", "pendulum"), solver).make_solver()
    assert isinstance(builtin, PortfolioSolver) and not isinstance(builtin.solver, PortfolioSolver)
    with pytest.raises(ConfigError, match=r"solver\.portfolio=\['guess', 'bogus'\].*does not "
                                          r"apply solver\.portfolio itself"):
        make_problem(env, dict(solver, portfolio=["guess", "bogus"]))
