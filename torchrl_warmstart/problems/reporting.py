"""The reporting half of a :class:`~torchrl_warmstart.problems.base.Problem`: what an
episode recorded and how the report shows it.

:class:`ProblemReporting` turns a driven episode into its per-step records
(:meth:`~ProblemReporting.records`), one summary row (:meth:`~ProblemReporting.summarize`),
the aggregate rows, log lines and dashboard metrics of an evaluation, and declares the
problem's report (:meth:`~ProblemReporting.report_spec`, a :class:`ReportSpec`: plain data,
whose ``figures`` / ``overview`` name the figure functions as ``"module:function"``).
:class:`Episode` is what the runner hands it. The half that defines the MPC problem
(scenes, plant, solver, expert) is
:class:`~torchrl_warmstart.problems.definition.ProblemDefinition`.

This module imports neither TorchRL nor a solver nor an env (``tests/test_layers.py``
checks it), so code that only reports (``torchrl_warmstart/report/``, the tables of
``evaluate`` and ``frontier``) depends on it alone.

Examples:
    >>> import numpy as np
    >>> class Demo(ProblemReporting):
    ...     name = "demo"
    ...     def records(self, rollout):
    ...         return {}
    ...     def summarize(self, episode):
    ...         return self.generic_summary(episode)
    >>> ep = Episode({"solve_time": np.array([0.002]), "policy_time": np.array([0.0]),
    ...               "n_evals": np.array([40.0])}, success=True, failure=False,
    ...              truncated=False, meta={"scene": "a", "method": "zeros", "cap": 50})
    >>> row = Demo().summarize(ep)
    >>> row["steps"], row["n_evals_mean"], round(row["solve_time_ms_mean"], 3)
    (1, 40.0, 2.0)
    >>> Demo.report_spec().table_prefix
    'demo'
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import defaultdict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Mapping, Sequence

import numpy as np

from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN

if TYPE_CHECKING:  # pragma: no cover - annotations only: no torch at import
    from tensordict import TensorDictBase

__all__ = ["ProblemReporting", "Episode", "ReportSpec", "SCENE_COLUMN"]


@dataclass
class Episode:
    """One finished episode: its per-step records and how it ended.

    Attributes:
        records: ``{field: array}`` for every field of the problem's ``record_fields``.
        success: the episode reached its goal (a lap completed, the goal disc reached).
        failure: it ended early for a failure (off the track, terminated on a hit).
        truncated: it was cut by the runner's ``max_steps`` (a segment evaluation) before
            the env ended it (an env time-out is neither a success nor a failure).
        meta: what it was (scene, method, cap, seed, start).
    """

    records: dict[str, np.ndarray]
    success: bool
    failure: bool
    truncated: bool
    meta: dict = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return int(len(next(iter(self.records.values())))) if self.records else 0

    @property
    def completed(self) -> bool:
        """Reached the goal, or drove its (cut) segment without failing."""
        return self.success or (self.truncated and not self.failure)


@dataclass(frozen=True)
class ReportSpec:
    """How the report shows a problem's episodes (plain data: the report builds the tables).

    Attributes:
        title: section title ("COBYLA path tracking").
        table_prefix: file prefix of its tables (``<prefix>_cap<K>.csv``).
        metrics: the table's metric columns (keys of the summary rows).
        compare_metrics: metrics of the paired comparisons.
        done_column: the column counting successes ("laps", "goals").
        done_key: the summary rows' success entry counted in ``done_column``.
        digits: decimals per metric in the table (default 2).
        cap_word: what a cap is ("evaluation cap", "samples K").
        pair_word: what a Wilcoxon pair is ("track x seed").
        split_names: names of the two splits.
        figures: ``"module:function"`` of ``f(runs, out_dir, suffix, opts) -> [Path]``, the
            figures of one experiment's runs (``None``: none).
        overview: ``"module:function"`` of ``f(runs, out_dir, opts) -> [Path]``, figures of
            all the problem's runs at once (``None``: none).
        done_key: the row entry of a success (``"lap_completed"``); a row's ``completed``
            (a cut segment driven without failing) counts instead where present.
        effort: the row entry the verdict compares first (``"n_evals_mean"``: evaluations
            per solve; MPPI's are its fixed samples, so it compares ``"steps"``).
        quality: the row entry of the episode's quality (lower is better; ``""``: none).
        quality_label: how the summary names it ("mean |xte| (m)").
        hits: the row entry of an episode's collisions (``"hit_steps"``; ``""``: none): the
            verdict weighs it right after the successes (hit-free episodes, then hit steps),
            and a start with more hits is never called better.
    """

    title: str
    table_prefix: str
    metrics: tuple[str, ...] = ("solve_time_ms_mean", "n_evals_mean")
    compare_metrics: tuple[str, ...] = ("solve_time_ms_mean", "n_evals_mean")
    done_column: str = "successes"
    done_key: str = "success"
    digits: Mapping[str, int] = field(default_factory=dict)
    cap_word: str = "cap"
    pair_word: str = "scene x seed"
    split_names: tuple[str, str] = ("train", "test")
    figures: str | None = None
    overview: str | None = None
    effort: str = "n_evals_mean"
    quality: str = ""
    quality_label: str = ""
    hits: str = ""


class ProblemReporting(ABC):
    """What a problem records of an episode and how the report shows it.

    Subclasses implement :meth:`records` and :meth:`summarize`; everything else has a
    generic default. :class:`~torchrl_warmstart.problems.base.Problem` is this and
    :class:`~torchrl_warmstart.problems.definition.ProblemDefinition` at once.

    Class attributes:
        name: the registry key (the report's default title and table prefix).
        record_fields: the per-step records of an episode (CSV columns).
        records_dir: the evaluation's folder of per-episode records.

    Examples:
        >>> sorted(ProblemReporting.__abstractmethods__)
        ['records', 'summarize']
    """

    name: ClassVar[str] = ""
    record_fields: ClassVar[tuple[str, ...]] = ()
    records_dir: ClassVar[str] = "episodes"

    # ------------------------------------------------------------------ records
    @abstractmethod
    def records(self, rollout: TensorDictBase) -> dict[str, np.ndarray]:
        """Per-step records (float64 arrays, one per ``record_fields`` entry) of a rollout.

        :meth:`solver_records` gives the generic columns (step, evaluations, times, quality).
        """

    @staticmethod
    def column(td: TensorDictBase, key, n: int) -> np.ndarray:
        """``td[key]`` of a ``[n]`` rollout as a flat float64 array."""
        return td.get(key).reshape(n).double().numpy()

    @classmethod
    def solver_records(cls, rollout: TensorDictBase, quality_field: str = "quality"
                       ) -> dict[str, np.ndarray]:
        """The columns every problem records: ``step``, ``n_evals``, ``solve_time``,
        ``policy_time``, ``step_time`` (the step's reported time) and the plan quality
        (under ``quality_field``)."""
        nxt = rollout.get("next")
        n = rollout.batch_size[0]
        solve = cls.column(nxt, ("mpc", "solve_time"), n)
        policy = cls.column(rollout, "policy_time", n)
        return {"step": np.arange(n, dtype=np.float64),
                "n_evals": cls.column(nxt, ("mpc", "n_evals"), n),
                "solve_time": solve, "policy_time": policy,
                # the env's loop cannot time the controller's observation and query apart
                # from the plant's: its step is solve + inference
                "step_time": solve + policy,
                quality_field: cls.column(nxt, ("mpc", "quality"), n)}

    # ------------------------------------------------------------------ summary rows
    @staticmethod
    def timing_summary(records: Mapping[str, np.ndarray]) -> dict[str, float]:
        """Mean ms per step of the controller's whole step (what is reported: observation,
        warm start, query and solve, as a deployment pays it; where the episode ran through
        the TorchRL env, solve + inference), of each part, and the mean evaluations per
        solve."""
        if "step_time" in records:
            total = records["step_time"]
        else:  # records written before the controller's step was recorded
            total = records["solve_time"] + records["policy_time"]
        return {"solve_time_ms_mean": float(total.mean() * 1e3),
                "solver_time_ms_mean": float(records["solve_time"].mean() * 1e3),
                "policy_time_ms_mean": float(records["policy_time"].mean() * 1e3),
                "n_evals_mean": float(records["n_evals"].mean())}

    @abstractmethod
    def summarize(self, episode: Episode) -> dict:
        """One row of the evaluation summary (``episode.meta`` included); start from
        :meth:`generic_summary` to fit the generic report table."""

    def generic_summary(self, episode: Episode) -> dict:
        """The row entries every problem can give: ``episode.meta``, ``steps``, ``success``,
        ``failure``, ``completed`` and the :meth:`timing_summary` of its records."""
        return {**episode.meta, "steps": episode.steps, "success": episode.success,
                "failure": episode.failure, "completed": episode.completed,
                **self.timing_summary(episode.records)}

    @staticmethod
    def rows_by_job(rows: Sequence[dict]) -> list[tuple[tuple, list[dict]]]:
        """``((scene, method, cap), rows)`` groups of summary rows, sorted by key (what every
        :meth:`aggregate` averages over: the seeds and starts of one job).

        Examples:
            >>> rows = [{SCENE_COLUMN: "b", "method": "zeros", "cap": 5, "seed": s} for s in (0, 1)]
            >>> [(k, len(rs)) for k, rs in ProblemReporting.rows_by_job(rows)]
            [(('b', 'zeros', 5), 2)]
        """
        groups: dict[tuple, list[dict]] = defaultdict(list)
        for r in rows:
            groups[(r[SCENE_COLUMN], r["method"], r["cap"])].append(r)
        return sorted(groups.items())

    def aggregate(self, rows: Sequence[dict]) -> list[dict]:
        """Mean over seeds (and starts) per (scene, method, cap): counts are summed."""
        out = []
        for (scene, method, cap), rs in self.rows_by_job(rows):
            row: dict[str, Any] = {SCENE_COLUMN: scene, "method": method, "cap": cap,
                                   "episodes": len(rs)}
            for k, v in rs[0].items():
                if k in row or k in ("seed", "spawn", "start", "problem"):
                    continue
                vals = [r.get(k) for r in rs]
                if all(isinstance(x, bool) for x in vals):
                    row[k] = int(sum(vals))
                elif all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in vals):
                    row[k] = float(np.mean(vals))
            out.append(row)
        return out

    def eval_metrics(self, aggregate_row: Mapping) -> dict[str, float]:
        """What the training run logs of one aggregate row (``eval/...`` dashboard)."""
        return {k: float(v) for k, v in aggregate_row.items()
                if isinstance(v, (int, float)) and not isinstance(v, bool)
                and k not in ("cap", "episodes") and math.isfinite(float(v))}

    def log_line(self, aggregate_row: Mapping) -> str:
        """One human-readable line of an aggregate row."""
        a = aggregate_row
        return (f"{a[SCENE_COLUMN]:<13} {a['method']:<9} cap {a['cap']:>4}: "
                f"{a.get('solve_time_ms_mean', float('nan')):6.2f} ms/step, "
                f"{a.get('success', 0)}/{a['episodes']} successes")

    def step_metrics(self, next_td: TensorDictBase) -> dict[str, float]:
        """Training-dashboard metrics of a batch of steps (``next`` entries), e.g. mean |xte|."""
        return {}

    # ------------------------------------------------------------------ rows and figures
    def episode_meta(self, start: int) -> dict:
        """What names a start in rows and file names (``{}`` for a single start)."""
        return {} if start == 0 else {"start": int(start)}

    def episode_figures(self, episodes: Mapping[tuple, Episode], scenes: Mapping[str, Any],
                        methods: Sequence[str], caps: Sequence[int], seeds: Sequence[int],
                        out) -> list:
        """Figures of an evaluation (``episodes`` keyed by (scene, method, cap, seed, start))."""
        return []

    # ------------------------------------------------------------------ report
    @classmethod
    def report_spec(cls) -> ReportSpec:
        """How the report tabulates this problem; the default is the generic table: successes
        (the rows' ``success``), solve time and evaluations, per scene and method (rows as
        :meth:`generic_summary` writes them)."""
        return ReportSpec(title=cls.name.replace("_", " "), table_prefix=cls.name)
