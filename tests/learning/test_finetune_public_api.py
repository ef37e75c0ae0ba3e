"""Issue 28 item 6: fine-tuning resumes through public TorchRL API only.

The collector's carrier, the env's collector link and the collector's frame counters are
TorchRL's private state; the resume point is made of a
:class:`~torchrl_warmstart.envs.resumable.ResumableEnv` instead, and no module of the
package reads or writes those names again.
"""
from __future__ import annotations

import ast
import pickle
from pathlib import Path

import torch
from torchrl.collectors import Collector
from torchrl.envs import Compose, PendulumEnv, RewardSum, StepCounter

from torchrl_warmstart.envs.resumable import ResumableEnv

PACKAGE = Path(__file__).resolve().parents[2] / "torchrl_warmstart"
#: TorchRL-private names the package once used (collector state, the env's collector link,
#: the loss's mask helper); ``_shuttle`` is the carrier's name in older TorchRL releases
PRIVATE_TORCHRL = {"_carrier", "_collector", "_frames", "_iter", "_shuttle", "_loss_mask_keys"}


def test_no_module_touches_private_torchrl_state():
    hits = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            name = (node.attr if isinstance(node, ast.Attribute) else
                    node.value if isinstance(node, ast.Constant) and isinstance(node.value, str)
                    else None)  # obj._x, and getattr(obj, "_x") / obj.__dict__["_x"]
            if name in PRIVATE_TORCHRL:
                hits.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno}: {name}")
    assert not hits, "private TorchRL attributes used:\n" + "\n".join(hits)


def _env() -> ResumableEnv:
    return ResumableEnv(PendulumEnv(), Compose(StepCounter(), RewardSum()))


def _batches(collector, n: int) -> list:
    out = []
    for i, data in enumerate(collector):
        out.append(data)
        if i + 1 == n:
            break
    return out


def test_a_collector_built_from_a_restored_env_continues_the_saved_episode():
    torch.manual_seed(0)
    env = _env()
    env.set_seed(0)
    ref = Collector(env, None, frames_per_batch=5, total_frames=-1)
    first = _batches(ref, 1)[0]
    snapshot = ResumableEnv.snapshot(env)  # between two batches, as the checkpointer does
    assert env.collector is ref  # pickling left the original's collector link alone
    rng = torch.get_rng_state()
    second = _batches(ref, 1)[0]

    restored = ResumableEnv.restore(snapshot)
    assert restored.collector is None  # the weak reference was not pickled
    resumed = Collector(restored, None, frames_per_batch=5, total_frames=-1)
    assert restored.collector is resumed
    torch.set_rng_state(rng)
    again = _batches(resumed, 1)[0]

    assert first["step_count"].flatten().tolist() == [0, 1, 2, 3, 4]
    assert again["step_count"].flatten().tolist() == [5, 6, 7, 8, 9]  # no reset in between
    for key in ("th", "thdot", "action", ("next", "th"), ("next", "reward"),
                ("next", "episode_reward")):
        assert torch.equal(again[key], second[key]), key
    ref.shutdown()
    resumed.shutdown()


def test_a_resumable_env_behaves_as_a_transformed_env_until_asked_to_resume():
    env = _env()
    env.set_seed(1)
    td = env.reset()
    assert env.last_output is td
    out, nxt = env.step_and_maybe_reset(env.rand_action(td))
    assert env.last_output is nxt and int(nxt["step_count"]) == 1
    env.resume_at(nxt)
    assert int(env.reset()["step_count"]) == 1  # once: the saved tensordict
    assert int(env.reset()["step_count"]) == 0  # then an ordinary reset
    copy = pickle.loads(pickle.dumps(env))
    assert isinstance(copy, ResumableEnv) and torch.equal(copy.last_output["th"],
                                                          env.last_output["th"])
