"""An evaluation's output directory: never overwrite another evaluation's episodes unasked.

``evaluate`` resumes: an episode whose files exist with the same key (config, and the
checkpoint's sha256 for ``learned``) is read back, not re-run. An episode file of the
same (scene, method, cap, seed) with ANOTHER key was made by another checkpoint or
config; re-running would replace it (and the summary) without a word. So would a summary
listing episodes this evaluation does not run. :func:`claim_output_dir` refuses both
unless ``overwrite=true`` (which empties the directory first).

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

__all__ = ["claim_output_dir"]


def claim_output_dir(out: str | os.PathLike, records_dir: str,
                     jobs: Sequence[tuple[str, str, int, int]], keys: Mapping[str, str],
                     default_key: str, overwrite: bool) -> None:
    """Checks (and with ``overwrite`` empties) ``out`` before an evaluation's first episode.

    Args:
        out: the output directory.
        records_dir: the problem's records folder (``laps`` / ``episodes``).
        jobs: the evaluation's ``(scene, method, cap, seed)`` jobs.
        keys: per method, the episode key where it differs from ``default_key``
            (``learned``: it includes the checkpoint's sha256).
        default_key: the episode key of the other methods.
        overwrite: empty ``out`` instead of refusing.

    Raises:
        ConfigError: ``out`` cannot be written, or holds another evaluation's episodes
            (naming one of its files) and ``overwrite`` is false.
    """
    from torchrl_warmstart.infra.io import check_output_location
    from torchrl_warmstart.infra.run_dirs import start_over

    out = Path(out)
    check_output_location(out, "output_dir", need_bytes=1 << 20)
    if not out.is_dir():
        return
    if overwrite:
        start_over(out)
        return
    ours = {(str(t), str(m), int(c), int(s)) for t, m, c, s in jobs}
    fix = (f"choose another output_dir=, or pass overwrite=true to delete {out} first "
           "(an evaluation resumes only with the same config and checkpoint)")
    for f in sorted((out / records_dir).glob("*/*.json")):
        try:
            saved = json.loads(f.read_text())
            meta = saved["meta"]
            combo = (str(meta["track"]), str(meta["method"]), int(meta["cap"]), int(meta["seed"]))
        except (OSError, ValueError, KeyError, TypeError):
            continue  # unreadable: re-run (and rewritten) as before
        if combo in ours and saved.get("eval_key") != keys.get(combo[1], default_key):
            what = "checkpoint" if combo[1] == "learned" else "config"
            raise ConfigError(f"output_dir {out} holds episodes of another evaluation ({f} was "
                              f"made with another {what}); re-running would overwrite them and "
                              f"the summary: {fix}")
    summary = out / "summary.json"
    if summary.is_file():
        try:
            rows = json.loads(summary.read_text()).get("runs") or []
            listed = {(str(r["track"]), str(r["method"]), int(r["cap"]), int(r["seed"]))
                      for r in rows}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            listed = set()
        dropped = sorted(listed - ours)
        if dropped:
            raise ConfigError(f"output_dir {out} holds the summary of another evaluation (it "
                              f"lists {len(dropped)} episode group(s) this one does not run, "
                              f"e.g. {dropped[0]}); re-running would replace it: {fix}")
