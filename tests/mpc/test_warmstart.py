from __future__ import annotations

import torch
from tensordict import TensorDict

from torchrl_warmstart.mpc import PreviousSolutionWarmStart, ZerosWarmStart, shift_solution


def test_shift_drops_first_and_repeats_last():
    sol = torch.arange(50.0).view(25, 2)
    out = shift_solution(sol)
    assert torch.equal(out[:-1], sol[1:])
    assert torch.equal(out[-1], sol[-1])


def test_warmstarts_are_batched_tensordict_modules():
    td = TensorDict({("mpc", "solution"): torch.randn(4, 25, 2)}, [4])
    z = ZerosWarmStart(25)(td.clone())["action"]
    assert z.shape == (4, 25, 2) and z.abs().sum() == 0
    p = PreviousSolutionWarmStart()(td.clone())["action"]
    assert torch.equal(p[:, :-1], td["mpc", "solution"][:, 1:])


# ----------------------------------------------------------------------------- issue 28 C
import ast  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from torchrl_warmstart.mpc import warmstart as ws  # noqa: E402


@pytest.mark.parametrize("shape", [(25, 2), (3, 1), (1, 2), (4, 25, 2), (2, 3, 5, 1)])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_numpy_torch_and_tensordict_shifts_give_the_same_values(shape, dtype):
    x = np.random.default_rng(sum(shape)).standard_normal(shape).astype(dtype)
    by_numpy = ws.shift_plan(x)
    by_torch = ws.shift_solution(torch.from_numpy(x)).numpy()
    batch = list(shape[:-2])
    td = TensorDict({("mpc", "solution"): torch.from_numpy(x.copy())}, batch)
    by_td = PreviousSolutionWarmStart()(td)["action"].numpy()
    assert by_numpy.dtype == by_torch.dtype == by_td.dtype == dtype
    assert by_numpy.tobytes() == by_torch.tobytes() == by_td.tobytes()  # bit for bit
    out = np.full_like(x, np.nan)
    assert ws.shift_plan(x, out) is out and out.tobytes() == by_numpy.tobytes()
    assert np.array_equal(by_numpy[..., :-1, :], x[..., 1:, :])
    assert np.array_equal(by_numpy[..., -1, :], x[..., -1, :])


def test_every_module_takes_the_names_from_the_one_registry():
    from torchrl_warmstart.config import warmstarts as cw
    from torchrl_warmstart.mpc import controller, portfolio

    assert controller.GUESS_SOURCES is ws.CLASSICAL
    assert portfolio.PORTFOLIO_CANDIDATES is ws.PORTFOLIO_CANDIDATES
    assert cw.WARMSTARTS is ws.WARMSTARTS
    assert controller.shift_plan is ws.shift_plan
    assert ws.WARMSTARTS == ("zeros", "previous", "learned")  # the order rows are written in
    assert ws.PORTFOLIO_CANDIDATES == ("guess", "previous", "zeros")  # the tie-break order
    assert set(ws.WARM_STARTS) == {"zeros", "previous", "learned", "residual", "guess"}
    from torchrl_warmstart.infra.config_schema import EvalConfig

    assert set(EvalConfig().baselines) <= set(ws.CLASSICAL)  # the schema cannot import it


def _strings(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    docs = {id(n.body[0].value) for n in ast.walk(tree)
            if isinstance(n, (ast.Module, ast.FunctionDef, ast.ClassDef)) and n.body
            and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}
    return {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
            and isinstance(n.value, str) and id(n) not in docs}


def test_the_stop_rules_know_no_warm_start_name():
    stop = Path(ws.__file__).with_name("stop.py")
    assert not _strings(stop) & set(ws.WARM_STARTS)
    from torchrl_warmstart.mpc.stop import start_solver_overrides

    cfg = {"rule": "converge", "rhobeg": 0.1, "rhoend": 0.01, "rhobeg_by_start": {"b": 0.02}}
    assert start_solver_overrides(cfg, "b", starts=("a", "b"))["stop"]["rhobeg"] == 0.02
    with pytest.raises(ValueError, match="'b' is not a start name"):
        start_solver_overrides(cfg, "a", starts=ws.WARMSTARTS)


def test_the_builder_passes_the_registry_names_to_the_stop_rules():
    from torchrl_warmstart.config.warmstarts import start_overrides
    from torchrl_warmstart.infra.errors import ConfigError

    cfg = {"rule": "converge", "rhobeg": 0.1, "rhoend": 0.01,
           "rhobeg_by_start": {"zeros": 0.27, "previous": 0.07}}
    assert start_overrides(cfg, "previous")["stop"]["rhobeg"] == 0.07
    assert start_overrides(cfg, "learned") == {}
    with pytest.raises(ConfigError, match="previus.*is not a start name"):
        start_overrides(dict(cfg, rhobeg_by_start={"previus": 0.07}), "zeros")


def test_reads_previous_sees_a_residual_policy_in_every_face():
    from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
    from torchrl_warmstart.learning.policy import make_policy

    for residual in (False, True):
        pol = make_policy(4, 5, torch.tensor([1.0, 2.0]), hidden=(8,), residual=residual)
        fast = NumpyWarmStart(pol)
        faces = (pol, pol.module, fast, fast.controller_warm_start())
        assert [ws.reads_previous(f) for f in faces] == [residual] * 4
        assert ws.warm_start_name(pol) == ("residual" if residual else "learned")
    assert ws.reads_previous("previous") and not ws.reads_previous("zeros")
    assert not ws.reads_previous(ZerosWarmStart(5)) and not ws.reads_previous(np.zeros)


def test_make_warmstart_builds_the_numpy_twin_that_evaluate_drives():
    from torchrl_warmstart.config.warmstarts import make_warmstart
    from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
    from torchrl_warmstart.learning.policy import make_policy

    pol = make_policy(4, 5, torch.tensor([1.0, 2.0]), hidden=(8,))
    fast = make_warmstart("learned", 5, policy=pol, fast_inference=True)
    assert isinstance(fast, NumpyWarmStart)
    assert make_warmstart("learned", 5, policy=fast, fast_inference=True) is fast
    assert make_warmstart("learned", 5, policy=pol) is pol
    td = TensorDict({"observation": torch.randn(4)}, [])
    assert torch.allclose(fast(td.clone())["action"], pol(td.clone())["action"], atol=1e-5)
