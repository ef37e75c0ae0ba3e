"""Checkpoints that cannot lie: checksummed weights, no half-written file on a full disk."""
from __future__ import annotations

import errno
import os
import shutil
import subprocess
from collections import namedtuple
from pathlib import Path

import pytest
import torch

from torchrl_warmstart.infra import io as _logging
from torchrl_warmstart.infra.io import DiskFullError, atomic_write, atomic_write_bytes
from torchrl_warmstart.learning.checkpoint import load_checkpoint, load_policy, save_checkpoint
from torchrl_warmstart.learning.finetune_state import load_finetune_state, save_finetune_state
from torchrl_warmstart.learning.policy import make_policy


def _policy():
    torch.manual_seed(0)
    return make_policy(25, 25, torch.tensor([0.4189, 5.0]), hidden=(16,))


def test_overwritten_weight_bytes_are_detected_by_the_checksum(tmp_path):
    path = save_checkpoint(tmp_path / "policy.pt", _policy())
    load_policy(path)  # intact: loads
    weight = next(v for k, v in load_checkpoint(path)["state_dict"].items() if "weight" in k)
    raw = weight.contiguous().view(-1).view(torch.uint8).numpy().tobytes()
    data = path.read_bytes()
    at = data.find(raw[:64])
    assert at > 0, "the weights are stored uncompressed in torch's zip format"
    path.write_bytes(data[:at + 8] + bytes(16) + data[at + 24:])  # zero 4 floats in place
    with pytest.raises(ValueError, match="sha256") as err:
        load_policy(path)
    assert str(path) in str(err.value)


def test_a_checkpoint_without_checksum_still_loads(tmp_path):
    path = save_checkpoint(tmp_path / "policy.pt", _policy())
    ckpt = torch.load(path, weights_only=True)
    del ckpt["sha256"]
    torch.save(ckpt, path)
    assert load_policy(path) is not None


_Usage = namedtuple("_Usage", "total used free")


def test_a_full_disk_is_reported_before_writing_and_keeps_the_old_file(tmp_path, monkeypatch):
    old = atomic_write_bytes(tmp_path / "state.pt", b"previous")
    monkeypatch.setattr(_logging.shutil, "disk_usage", lambda p: _Usage(10 ** 9, 10 ** 9, 1000))
    with pytest.raises(DiskFullError, match=r"needs \d+ bytes") as err:
        save_finetune_state(tmp_path / "state.pt", {"x": torch.zeros(1000)})
    assert str(tmp_path / "state.pt") in str(err.value)
    assert old.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.pt"]  # no temporary left


def test_enospc_while_writing_is_a_clear_error_without_a_partial_file(tmp_path):
    def fill(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(DiskFullError, match="disk filled up while writing"):
        atomic_write(tmp_path / "f.bin", fill)
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def full_fs(tmp_path):
    """A 1 MiB tmpfs (needs root and a sandbox that allows mounts)."""
    mnt = tmp_path / "full"
    mnt.mkdir()
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1M", "tmpfs", str(mnt)],
                         capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_a_real_full_file_system_gives_a_clear_error_and_no_partial_file(full_fs):
    (full_fs / "ballast").write_bytes(bytes(700_000))
    state = {"buffer": torch.zeros(200_000)}  # 800 kB: does not fit
    with pytest.raises(DiskFullError, match=str(full_fs / "finetune_state.pt")):
        save_finetune_state(full_fs / "finetune_state.pt", state)
    # without the size check the write itself fails (ENOSPC for a plain write, an
    # "iostream error" from torch.save): still a clear error, still atomic
    with pytest.raises(DiskFullError, match="disk filled up"):
        atomic_write(full_fs / "other.bin", lambda p: p.write_bytes(bytes(800_000)))
    with pytest.raises(DiskFullError, match="disk filled up"):
        atomic_write(full_fs / "other.pt", lambda p: torch.save(state, p))
    assert sorted(p.name for p in full_fs.iterdir()) == ["ballast"]
    small = {"x": torch.zeros(10)}
    (full_fs / "ballast").unlink()
    save_finetune_state(full_fs / "finetune_state.pt", small)
    assert torch.equal(load_finetune_state(full_fs / "finetune_state.pt")["x"], small["x"])


def test_a_memory_mapped_buffer_checks_the_disk_before_creating_its_files(tmp_path, monkeypatch):
    from tensordict import TensorDict

    from torchrl_warmstart.learning.dagger import make_gated_replay_buffer

    rb = make_gated_replay_buffer(10_000, 4, scratch_dir=tmp_path / "rb")
    monkeypatch.setattr(_logging.shutil, "disk_usage", lambda p: _Usage(10 ** 9, 10 ** 9, 10 ** 5))
    # 10 000 x (100 float32 + the buffer's int64 index)
    with pytest.raises(DiskFullError, match=r"needs 40\d{5} bytes"):
        rb.extend(TensorDict({"x": torch.zeros(3, 100)}, [3]))
    assert not any((tmp_path / "rb").iterdir())  # no memory-mapped file was created
    monkeypatch.undo()
    rb = make_gated_replay_buffer(10_000, 4, scratch_dir=tmp_path / "rb")
    rb.extend(TensorDict({"x": torch.zeros(3, 100)}, [3]))
    assert len(rb) == 3
