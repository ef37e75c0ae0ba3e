"""Fine-tuning: built objects in, exact resume, bounded and verified resume points, workers."""
from __future__ import annotations

from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from torchrl_warmstart.config import finetune_builders as fb
from torchrl_warmstart.learning.finetune import STATE_FILE, FinetuneSettings, finetune
from torchrl_warmstart.learning.finetune_state import FinetuneStateError, load_finetune_state
from torchrl_warmstart.learning.policy import make_policy

CONF = str(Path(__file__).resolve().parents[2] / "conf")


def _cfg(exp: str = "smoke", **collector) -> dict:
    """A smoke experiment shrunk to a few seconds: 40 frames in batches of 10."""
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("train", overrides=[f"+exp={exp}", "progress_bar=false", "data.dir=/tmp"])
    c = OmegaConf.to_container(cfg, resolve=True)
    if exp == "nav_smoke":  # MPPI: the expert's generator and sampling are exercised
        c["expert"]["num_samples"] = 64
        c["loss"]["dagger_threshold"] = 0.0
    else:
        c["solver"]["max_evals"] = 10
        c["expert"]["max_evals"] = 20
    c["policy"].update(hidden=[16, 16], critic_hidden=[16, 16])
    c["buffer"].update(batch_size=8)
    c["collector"].update({"frames_per_batch": 10, "total_frames": 40, "utd_ratio": 0.5,
                           "checkpoint_every": 5, "critic_warmup_frames": 10,
                           "max_episode_steps": 15, **collector})
    return c


def _policy(seed: int = 0, cfg: dict | None = None):
    """A fresh actor sized for ``cfg``'s env (the path-tracking smoke env by default)."""
    obs_dim, high = 25, torch.tensor([0.4189, 5.0])
    if cfg is not None:
        env = fb.make_finetune_env(cfg, seed=0)
        obs_dim = env.observation_spec["observation"].shape[-1]
        high = env.action_spec.space.high[0].clone()
    torch.manual_seed(seed)
    return make_policy(obs_dim, 25, high, hidden=(16, 16))


def _weights(policy) -> list[torch.Tensor]:
    return [p.detach().clone() for p in policy.parameters()]


class _Killed(RuntimeError):
    pass


def _run(cfg, run_dir, policy, kill_after_frames: int | None = None, resume: bool = True):
    def log_fn(metrics, step):
        if kill_after_frames is not None and step > kill_after_frames:
            raise _Killed  # the process dies before this batch's resume point is written

    return fb.run_finetune(cfg, policy, run_dir, seed=0, lambda_=0.5, resume=resume,
                           log_fn=log_fn, progress_bar=False)


@pytest.mark.parametrize("exp", ["smoke", "nav_smoke"])
def test_resumed_fine_tuning_equals_an_uninterrupted_run_bit_for_bit(tmp_path, exp):
    cfg = _cfg(exp)
    ref_policy = _policy(cfg=cfg)
    ref = _run(cfg, tmp_path / "ref", ref_policy)
    assert ref["dagger_queries"] > 0  # the expert (and its RNG) is part of the run

    policy = _policy(cfg=cfg)
    with pytest.raises(_Killed):
        _run(cfg, tmp_path / "cut", policy, kill_after_frames=20)
    st = load_finetune_state(tmp_path / "cut" / STATE_FILE)
    assert st["counters"]["frames"] == 20  # the resume point of the second batch
    resumed_policy = _policy(seed=123, cfg=cfg)  # a fresh start: the weights come from the file
    out = _run(cfg, tmp_path / "cut", resumed_policy)

    assert out["frames"] == ref["frames"] == 40
    assert out["updates"] == ref["updates"]
    assert out["dagger_queries"] == ref["dagger_queries"]  # cumulative across the resume
    for a, b in zip(_weights(ref_policy), _weights(resumed_policy)):
        assert torch.equal(a, b)


def test_resume_point_holds_only_the_filled_part_of_the_buffer(tmp_path):
    cfg = _cfg()
    cfg["buffer"]["capacity"] = 100_000
    _run(cfg, tmp_path, _policy())
    st = load_finetune_state(tmp_path / STATE_FILE)
    assert st["buffer"]["len"] == 40 and st["buffer"]["data"].batch_size[0] == 40
    size = (tmp_path / STATE_FILE).stat().st_size
    cfg["buffer"]["capacity"] = 50
    _run(cfg, tmp_path / "small", _policy())
    # same data, capacity 2000x smaller: the file size does not depend on the capacity
    assert abs((tmp_path / "small" / STATE_FILE).stat().st_size - size) < 0.05 * size


def test_truncated_or_tampered_resume_point_names_the_file_and_the_fix(tmp_path):
    cfg = _cfg(total_frames=10)
    _run(cfg, tmp_path, _policy())
    path = tmp_path / STATE_FILE
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(FinetuneStateError, match="resume=true.*overwrite=true") as err:
        _run(cfg, tmp_path, _policy())
    assert str(path) in str(err.value)
    tampered = bytearray(data)
    mid = len(tampered) // 2
    tampered[mid:mid + 64] = bytes(64)
    path.write_bytes(bytes(tampered))
    with pytest.raises(FinetuneStateError, match=str(path)):
        load_finetune_state(path)


def test_settings_are_validated():
    with pytest.raises(ValueError, match="frames_per_batch"):
        FinetuneSettings(total_frames=10, frames_per_batch=0)
    with pytest.raises(ValueError, match="multiple of num_workers"):
        FinetuneSettings(total_frames=10, frames_per_batch=5, num_workers=2)


# two worker processes take ~1 min to start on 2 shared cores: the 2-worker case is slow
@pytest.mark.parametrize("workers, sync", [(1, True),
                                           pytest.param(2, True, marks=pytest.mark.slow),
                                           pytest.param(2, False, marks=pytest.mark.slow)])
def test_collector_workers_give_valid_batches_and_a_resumable_checkpoint(tmp_path, workers,
                                                                          sync):
    cfg = _cfg(num_workers=workers, sync=sync, total_frames=20)
    logged = []
    out = fb.run_finetune(cfg, _policy(), tmp_path, seed=0, lambda_=0.5, resume=False,
                          log_fn=lambda m, step: logged.append((step, m)), progress_bar=False)
    assert out["frames"] == 20 and [s for s, _ in logged] == [10, 20]
    st = load_finetune_state(tmp_path / STATE_FILE)
    data = st["buffer"]["data"]
    assert st["buffer"]["len"] == 20 and data.batch_size == (20,)
    assert data["action"].shape == (20, 25, 2) and data["next", "observation"].shape == (20, 25)
    valid = data["next", "expert", "valid"]
    assert valid.dtype == torch.bool and int(valid.sum()) == out["dagger_queries"]
    assert torch.isfinite(data["next", "reward"]).all()
    # the workers' env steps are real: solver evaluations were counted (the batch's metrics;
    # the buffer keeps only what the loss reads)
    assert all(m["train/n_evals"] > 0 for _, m in logged)

    cfg["collector"]["total_frames"] = 30
    policy = _policy(seed=7)
    more = fb.run_finetune(cfg, policy, tmp_path, seed=0, lambda_=0.5, resume=True,
                           progress_bar=False)
    assert more["frames"] == 30 and more["updates"] == 15
    assert more["dagger_queries"] >= out["dagger_queries"]  # cumulative
    assert load_finetune_state(tmp_path / STATE_FILE)["buffer"]["len"] == 30


def test_collector_settings_errors_name_the_config_key():
    with pytest.raises(ValueError, match=r"collector.frames_per_batch=0"):
        fb.make_finetune_settings({**_cfg()["collector"], "frames_per_batch": 0}, seed=0)
    with pytest.raises(ValueError, match=r"collector.total_frames is missing"):
        fb.make_finetune_settings({"frames_per_batch": 10}, seed=0)


def test_step_metrics_read_domain_neutral_keys_only():
    from tensordict import TensorDict

    from torchrl_warmstart.learning.finetune import step_metrics

    td = TensorDict({("next", "mpc", "quality"): torch.full((2, 1), 1.0),
                     ("next", "expert", "guess_quality"): torch.full((2, 1), 2.0),
                     ("next", "mpc", "n_evals"): torch.tensor([[2], [4]])}, [2])
    assert step_metrics(td) == {"train/n_evals": 3.0, "train/plan_quality": 1.0,
                                "train/guess_quality": 2.0}
    # the pre-rename names are not read any more
    old = TensorDict({("next", "mpc", "plan_xte"): torch.full((2, 1), 3.0),
                      ("next", "expert", "guess_xte"): torch.full((2, 1), 4.0)}, [2])
    assert step_metrics(old) == {}


@pytest.mark.parametrize("actor_objective", ["critic", "cost"])
def test_the_replay_buffer_keeps_what_the_loss_reads_and_the_loss_is_unchanged(
        tmp_path, actor_objective):
    """The buffer stores only the loss's entries (a collected batch has ~50); a loss on a
    batch cut to those entries gives the same values, bit for bit, as on the whole batch."""
    from torchrl_warmstart.learning.dagger import ensure_expert_keys
    from torchrl_warmstart.learning.finetune import finetune, replay_keys

    cfg = _cfg()
    cfg["loss"]["actor_objective"] = actor_objective
    policy = _policy(cfg=cfg)
    parts = fb.make_finetune_parts(cfg, policy, seed=0, lambda_=0.5)
    collector = fb.make_collector(cfg["collector"], parts["env"], parts["exploration"])
    batch = next(iter(collector))
    collector.shutdown()
    batch = ensure_expert_keys(batch.reshape(-1), 25, 2)
    keys = replay_keys(parts["loss"])
    assert keys is not None and len(keys) < len(list(batch.keys(True, True))) / 3
    cut = batch.select(*keys, strict=False)  # a key the batch lacks (priority_weight) stays out
    torch.manual_seed(1)
    whole = parts["loss"](batch.clone())
    torch.manual_seed(1)
    small = parts["loss"](cut.clone())
    for k in ("loss_actor", "loss_imitation", "loss_value"):
        if k in whole.keys():
            assert torch.equal(whole[k], small[k]), k

    rb = parts["replay_buffer"]
    finetune(**parts, run_dir=tmp_path)
    stored = set(rb.storage[0].keys(True, True)) - {"index"}  # the buffer's own entry
    assert stored == set(cut.keys(True, True))


@pytest.mark.parametrize("actor_objective", ["critic", "cost"])
def test_fine_tuning_uses_the_problem_it_is_given_and_builds_none(monkeypatch, actor_objective):
    """``train`` builds its problem once: the envs, the loss and the batch metrics of
    fine-tuning take that one (no ``make_problem`` of their own)."""
    from torchrl_warmstart.problems import make_problem

    cfg = _cfg()
    cfg["loss"]["actor_objective"] = actor_objective
    problem = make_problem(cfg["env"], cfg["solver"], cfg["expert"])

    def refuse(*args, **kwargs):
        raise AssertionError("make_problem called again")

    monkeypatch.setattr(fb, "make_problem", refuse)
    parts = fb.make_finetune_parts(cfg, _policy(), seed=0, lambda_=0.5, problem=problem)
    assert parts["batch_metrics"] == problem.step_metrics
    if actor_objective == "cost":
        fb.check_finetune_capabilities({**cfg, "ablation": {"rl": True, "name": "cost"}}, problem)
    parts["env"].close()
