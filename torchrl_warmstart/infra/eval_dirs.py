"""An evaluation's output directory: never overwrite another evaluation's episodes unasked.

``evaluate`` resumes: an episode whose files exist with the same key (config, and the
checkpoint's sha256 for ``learned``) is read back, not re-run. An episode file of the
same (scene, method, cap, seed) with ANOTHER key was made by another checkpoint or
config; re-running would replace it (and the summary) without a word. So would a summary
listing episodes this evaluation does not run. :func:`claim_output_dir` refuses both
unless ``overwrite=true`` (which empties the directory first). An episode's key also holds
its scene's content hash: a scene name that now means other geometry is refused as such.
Only an evaluation's directory is used at all (:mod:`~torchrl_warmstart.infra.ownership`).

Example:
    >>> import tempfile
    >>> claim_output_dir(tempfile.mkdtemp(), "laps", [("generated_0", "zeros", 20, 0)],
    ...                  {}, "k", overwrite=False)
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Mapping, Sequence

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN, upgrade_row

__all__ = ["claim_output_dir", "episode_key"]


def episode_key(base_key: str, scene_sha256: str | None) -> str:
    """An episode's key: the evaluation's key (config, checkpoint) and its scene's content.

    Examples:
        >>> episode_key("k", "a" * 64) != episode_key("k", "b" * 64)
        True
        >>> episode_key("k", None)
        'k'
    """
    if not scene_sha256:
        return base_key
    from torchrl_warmstart.infra.run_info import config_hash

    return config_hash({"config": base_key, "scene_sha256": scene_sha256})


def claim_output_dir(out: str | os.PathLike, records_dir: str,
                     jobs: Sequence[tuple[str, str, int, int]], keys: Mapping[str, str],
                     default_key: str, overwrite: bool,
                     scene_digests: Mapping[str, str] | None = None) -> None:
    """Checks, takes (lock, marker) and with ``overwrite`` empties ``out`` before an
    evaluation's first episode.

    Args:
        out: the output directory.
        records_dir: the problem's records folder (``laps`` / ``episodes``).
        jobs: the evaluation's ``(scene, method, cap, seed)`` jobs.
        keys: per method, the episode key where it differs from ``default_key``
            (``learned``: it includes the checkpoint's sha256).
        default_key: the episode key of the other methods.
        overwrite: empty ``out`` instead of refusing.
        scene_digests: per scene name, the sha256 of its content (an episode's key is
            :func:`episode_key` of the method's key and it).

    Raises:
        ConfigError: ``out`` cannot be written; is not an evaluation's (a training run, a
            git work tree, a folder of other files: :mod:`~torchrl_warmstart.infra.ownership`);
            is in use by another process; or holds episodes of another evaluation (naming
            one of its files; a scene whose name now means other content is named as
            such) and ``overwrite`` is false.
    """
    from torchrl_warmstart.infra.io import check_output_location
    from torchrl_warmstart.infra.ownership import check_dir_owned, take_output_dir

    out = Path(out)
    digests = dict(scene_digests or {})
    check_output_location(out, "output_dir", need_bytes=1 << 20)
    fix = (f"choose another output_dir=, or pass overwrite=true to delete {out} first "
           "(an evaluation resumes only with the same config and checkpoint)")
    found = check_dir_owned(out, "evaluate", "output_dir", overwrite,
                            fix="choose another output_dir= (a new or empty directory)")
    if found is not None and not overwrite:
        _check_episodes(out, records_dir, jobs, keys, default_key, digests, fix)
    take_output_dir(out, "evaluate", "output_dir", overwrite)


def _check_episodes(out: Path, records_dir: str, jobs: Sequence[tuple[str, str, int, int]],
                    keys: Mapping[str, str], default_key: str, digests: Mapping[str, str],
                    fix: str) -> None:
    ours = {(str(t), str(m), int(c), int(s)) for t, m, c, s in jobs}
    for f in sorted((out / records_dir).glob("*/*.json")):
        try:
            saved = json.loads(f.read_text())
            meta = upgrade_row(saved["meta"])
            combo = (str(meta[SCENE_COLUMN]), str(meta["method"]), int(meta["cap"]), int(meta["seed"]))
        except (OSError, ValueError, KeyError, TypeError):
            continue  # unreadable: re-run (and rewritten) as before
        if combo not in ours:
            continue
        digest = digests.get(combo[0])
        if saved.get("eval_key") == episode_key(keys.get(combo[1], default_key), digest):
            continue
        old = saved.get("scene_sha256")
        if digest and old != digest and saved.get("eval_key") in (
                keys.get(combo[1], default_key), episode_key(keys.get(combo[1], default_key), old)):
            if old:
                raise ConfigError(f"output_dir {out} holds episodes of {combo[0]!r} made on other "
                                  f"geometry: the name now means other content ({digest[:12]}, "
                                  f"{f} was made on {old[:12]}); re-using them would report the "
                                  f"other geometry's numbers: {fix}")
            raise ConfigError(f"output_dir {out} holds episodes of {combo[0]!r} keyed by its name "
                              f"only ({f}, an older version): they cannot be told from another "
                              f"geometry's; {fix}")
        what = "checkpoint" if combo[1] == "learned" else "config"
        raise ConfigError(f"output_dir {out} holds episodes of another evaluation ({f} was "
                          f"made with another {what}); re-running would overwrite them and "
                          f"the summary: {fix}")
    summary = out / "summary.json"
    if summary.is_file():
        try:
            rows = json.loads(summary.read_text()).get("runs") or []
            listed = {(str(r[SCENE_COLUMN]), str(r["method"]), int(r["cap"]), int(r["seed"]))
                      for r in map(upgrade_row, rows)}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            listed = set()
        dropped = sorted(listed - ours)
        if dropped:
            raise ConfigError(f"output_dir {out} holds the summary of another evaluation (it "
                              f"lists {len(dropped)} episode group(s) this one does not run, "
                              f"e.g. {dropped[0]}); re-running would replace it: {fix}")
