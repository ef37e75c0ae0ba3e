"""Stop rules: when a plan is good enough for a solver to stop searching.

A rule is called as ``rule(cost, quality, n_evals) -> bool`` on every evaluated plan,
the first one (the initial guess) included, so a guess that already meets the rule costs
exactly one evaluation. ``quality`` is the problem's plan-quality measure (accumulated
|xte| in m for path tracking), ``cost`` the objective's value.

- :class:`NoStop`: never (the expert runs to its cap).
- :class:`QualityBelow`: ``quality < threshold`` (the paper's rule with 0.1 m). A plan that
  stands still on a straight has accumulated |xte| 0 and passes it.
- :class:`CostBelow`: ``cost <= f_target`` (PRIMA's / SciPy's absolute ``f_target``).
- :class:`QualityAndCost`: both, so that a good plan must also not be far from optimal.
- :class:`Stall`: the best cost improved by less than ``rel_tol`` (relative) over the last
  ``window`` evaluations (O(1) per evaluation: a ring buffer of the best-so-far values).
- :class:`Converge`: no early stop; the backend runs until its trust radius reaches
  ``rhoend``, from an initial radius ``rhobeg`` matched to the start (the solver reads
  both off the rule).
- :class:`CostOrConverge`: ``cost <= f_target``, and the backend's own convergence at
  trust radius ``rhoend`` (from one ``rhobeg`` for every start) ends a solve that cannot
  meet the target: a good guess stops at its first evaluation, and a state whose target is
  out of reach stops when the solver has converged instead of at the cap.
- :class:`NearTarget`: ``cost <= (1 + rel_tol) * target + abs_tol`` with a per-state
  ``target`` that the query carries (``query.stop_target``, e.g. a value head's prediction
  of the cost attainable at the state, set by
  :class:`~torchrl_warmstart.mpc.targeted.StopTargetSolver`).

A rule may define ``reset(query)``: a solver calls it once at the start of every solve
(before the first evaluation), so that a rule can read a per-state setting off the query
without any work per evaluation. Rules with state (:class:`Stall`) belong to one solver.

Configs (``conf/solver/stop/*.yaml``) are dicts with a ``rule`` key, built by
:func:`make_stop_rule`.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Collection, Mapping, Protocol, runtime_checkable

__all__ = ["StopRule", "NoStop", "QualityBelow", "CostBelow", "QualityAndCost", "Stall",
           "Converge", "CostOrConverge", "NearTarget", "MissingStopTargetError", "STOP_RULES", "make_stop_rule",
           "stop_rule_config", "start_solver_overrides"]


@runtime_checkable
class StopRule(Protocol):
    """``rule(cost, quality, n_evals) -> bool``: whether the solver may stop at this plan."""

    def __call__(self, cost: float, quality: float, n_evals: int) -> bool:
        ...


@dataclass(frozen=True)
class NoStop:
    """Never stops early (the expert: the cap alone ends the solve).

    Examples:
        >>> NoStop()(0.0, 0.0, 1)
        False
    """

    def __call__(self, cost: float, quality: float, n_evals: int) -> bool:
        return False


@dataclass(frozen=True)
class QualityBelow:
    """Stops when ``quality < threshold`` (the paper: accumulated |xte| < 0.1 m).

    Examples:
        >>> QualityBelow(0.1)(5.0, 0.05, 1), QualityBelow(0.1)(5.0, 0.2, 1)
        (True, False)
    """

    threshold: float

    def __call__(self, cost: float, quality: float, n_evals: int) -> bool:
        return quality < self.threshold


@dataclass(frozen=True)
class CostBelow:
    """Stops when ``cost <= f_target`` (an absolute target, as PRIMA's ``ftarget``).

    Examples:
        >>> CostBelow(1.0)(0.9, 3.0, 1), CostBelow(1.0)(1.1, 0.0, 1)
        (True, False)
    """

    f_target: float

    def __call__(self, cost: float, quality: float, n_evals: int) -> bool:
        return cost <= self.f_target


@dataclass(frozen=True)
class QualityAndCost:
    """Stops when ``quality < quality_max`` and ``cost <= cost_max``.

    Examples:
        >>> rule = QualityAndCost(quality_max=0.5, cost_max=1.0)
        >>> rule(0.8, 0.3, 1), rule(0.8, 0.6, 1), rule(25.0, 0.0, 1)
        (True, False, False)
    """

    quality_max: float
    cost_max: float

    def __call__(self, cost: float, quality: float, n_evals: int) -> bool:
        return quality < self.quality_max and cost <= self.cost_max


@dataclass
class Stall:
    """Stops when the best cost improved by at most ``rel_tol`` (relative) over ``window`` evaluations.

    At evaluation ``n > window`` it compares the best cost so far, ``b_n``, with the best
    cost ``window`` evaluations earlier, ``b_{n-window}``, and stops when
    ``b_{n-window} - b_n <= rel_tol * |b_{n-window}|``. The earlier values sit in a ring
    buffer allocated once, so a call costs O(1) and allocates nothing. A solve restarts
    the history at its first evaluation (``n_evals == 1``). No solve stops before
    ``window + 1`` evaluations, so a guess that is already optimal costs ``window + 1``.

    Args:
        rel_tol: relative improvement below which the search counts as stalled (>= 0).
        window: how many evaluations the improvement is measured over (>= 1).

    Examples:
        >>> rule = Stall(rel_tol=0.01, window=3)
        >>> [rule(c, 0.0, n) for n, c in enumerate([5.0, 4.0, 4.0, 3.99, 3.99, 3.99], 1)]
        [False, False, False, False, True, True]
    """

    rel_tol: float
    window: int

    def __post_init__(self) -> None:
        if not self.rel_tol >= 0:  # NaN too: it never stops
            raise ValueError(f"stall: rel_tol must be a number >= 0, got {self.rel_tol}")
        if int(self.window) != self.window or self.window < 1:
            raise ValueError(f"stall: window must be an integer >= 1, got {self.window}")
        self.window = int(self.window)
        self._buf = [math.inf] * self.window
        self._best = math.inf

    def __call__(self, cost: float, quality: float, n_evals: int) -> bool:
        if n_evals == 1:
            self._best = math.inf
        if cost < self._best:
            self._best = cost
        i = n_evals % self.window
        old = self._buf[i]  # the best cost at evaluation n_evals - window
        self._buf[i] = self._best
        return n_evals > self.window and old - self._best <= self.rel_tol * abs(old)


def _check_radii(rule: str, rhobeg: float, rhoend: float) -> None:
    if not 0 < rhoend <= rhobeg < math.inf:
        raise ValueError(f"{rule}: need 0 < rhoend <= rhobeg, got rhobeg={rhobeg}, rhoend={rhoend}")


@dataclass(frozen=True)
class Converge:
    """No early stop: the backend's own convergence at trust radius ``rhoend`` ends the solve.

    The solver takes ``rhobeg`` and ``rhoend`` from this rule instead of its own settings.
    ``rhobeg`` is the initial trust radius, in the solver's normalized units; match it to
    the start's typical distance from the optimum (a start already near the optimum needs
    a small one, from scratch a large one). :func:`start_solver_overrides` sets it per start
    from ``rhobeg_by_start`` in the rule's config (keyed by the start names the builder
    passes in: the warm-start registry's, :mod:`torchrl_warmstart.mpc.warmstart`).

    Examples:
        >>> Converge(rhobeg=0.05, rhoend=0.01)(0.0, 0.0, 1)
        False
    """

    rhobeg: float
    rhoend: float

    def __post_init__(self) -> None:
        _check_radii("converge", self.rhobeg, self.rhoend)

    def __call__(self, cost: float, quality: float, n_evals: int) -> bool:
        return False


@dataclass(frozen=True)
class CostOrConverge:
    """Stops at ``cost <= f_target``, or when the trust radius reaches ``rhoend``.

    The absolute target of :class:`CostBelow` and the convergence of :class:`Converge` in
    one rule with one ``rhobeg`` for every start (no per-start radius, so every start runs
    the same solver config): the solver takes ``rhobeg`` and ``rhoend`` from the rule.

    Examples:
        >>> rule = CostOrConverge(f_target=0.5, rhobeg=0.1, rhoend=0.005)
        >>> rule(0.4, 0.0, 1), rule(0.6, 0.0, 1)
        (True, False)
    """

    f_target: float
    rhobeg: float
    rhoend: float

    def __post_init__(self) -> None:
        _check_radii("cost_or_converge", self.rhobeg, self.rhoend)

    def __call__(self, cost: float, quality: float, n_evals: int) -> bool:
        return cost <= self.f_target


class MissingStopTargetError(ValueError):
    """A :class:`NearTarget` rule solved a query without a per-state target."""


@dataclass
class NearTarget:
    """Stops when ``cost <= (1 + rel_tol) * target + abs_tol``, ``target`` read off each query.

    :meth:`reset` reads ``query.stop_target`` (a float: the cost attainable at the state,
    e.g. a value head's prediction) at the start of every solve; the call itself is one
    comparison. ``abs_tol`` keeps a near-zero target attainable.

    Args:
        rel_tol: relative slack over the target (>= 0).
        abs_tol: absolute slack (>= 0), in cost units.

    Raises:
        MissingStopTargetError: (at ``reset``) the query has no ``stop_target``; wrap the
            solver in :class:`~torchrl_warmstart.mpc.targeted.StopTargetSolver`.

    Examples:
        >>> from types import SimpleNamespace
        >>> rule = NearTarget(rel_tol=0.5, abs_tol=0.0)
        >>> rule.reset(SimpleNamespace(stop_target=2.0))
        >>> rule(2.9, 0.0, 1), rule(3.1, 0.0, 1)
        (True, False)
    """

    rel_tol: float
    abs_tol: float

    def __post_init__(self) -> None:
        if not (self.rel_tol >= 0 and self.abs_tol >= 0):  # NaN too
            raise ValueError(f"near_target: rel_tol and abs_tol must be >= 0, got {self.rel_tol}, "
                             f"{self.abs_tol}")
        self._limit = -math.inf

    def reset(self, query: Any) -> None:
        """Reads the per-state target of the solve that starts now."""
        target = getattr(query, "stop_target", None)
        if target is None:
            raise MissingStopTargetError(
                "stop rule near_target needs a per-state target on the query "
                "(query.stop_target); build the solver through the problem (it wraps it in "
                "StopTargetSolver with the value head of solver.stop.value_head) or set "
                "query.stop_target yourself")
        self._limit = (1.0 + self.rel_tol) * float(target) + self.abs_tol

    def __call__(self, cost: float, quality: float, n_evals: int) -> bool:
        return cost <= self._limit


#: config name (``rule:``) -> class
STOP_RULES = {"none": NoStop, "quality_below": QualityBelow, "cost_below": CostBelow,
              "quality_and_cost": QualityAndCost, "stall": Stall, "converge": Converge,
              "cost_or_converge": CostOrConverge, "near_target": NearTarget}
#: config keys that describe how a rule is used, not the rule itself (kept out of the rule)
_DOC_KEYS = ("calibration", "note", "rhobeg_by_start", "value_head")


def make_stop_rule(cfg: Mapping[str, Any] | StopRule | None) -> StopRule:
    """A stop rule from a config ``{"rule": name, **fields}`` (or a rule, returned as is).

    Unknown keys are ignored when they are documentation (``calibration``, ``note``).

    Raises:
        ValueError: an unknown rule name or a missing / unknown field, naming the allowed ones;
            a field that is not a finite number (NaN never or always stops, silently); a
            negative target (``f_target``, ``threshold``, ``quality_max``, ``cost_max``: never
            met); a ``rhobeg_by_start`` radius that is not a number >= ``rhoend``.

    Examples:
        >>> make_stop_rule({"rule": "quality_below", "threshold": 0.1})
        QualityBelow(threshold=0.1)
        >>> make_stop_rule({"rule": "cost_below", "f_target": float("nan")})
        Traceback (most recent call last):
        ...
        ValueError: solver.stop.f_target=nan (rule 'cost_below') must be a finite number ...
        >>> make_stop_rule(None)
        NoStop()
    """
    if cfg is None:
        return NoStop()
    if not isinstance(cfg, Mapping):
        if callable(cfg):
            return cfg
        raise TypeError(f"a stop rule must be a mapping or a callable, got {type(cfg).__name__}")
    c = dict(cfg)
    name = c.pop("rule", None)
    if name not in STOP_RULES:
        raise ValueError(f"solver.stop.rule={name!r}; choose one of {sorted(STOP_RULES)}")
    for doc in _DOC_KEYS:
        c.pop(doc, None)
    cls = STOP_RULES[name]
    fields = set(cls.__dataclass_fields__)
    unknown = sorted(set(c) - fields)
    missing = sorted(fields - set(c))
    if unknown or missing:
        raise ValueError(f"solver.stop (rule {name!r}) takes exactly {sorted(fields)}; "
                         f"unknown: {unknown}, missing: {missing}")
    values = {}
    for k, v in c.items():
        try:
            values[k] = float(v)
        except (TypeError, ValueError) as err:
            raise ValueError(f"solver.stop.{k}={v!r} (rule {name!r}): every field must be a "
                             "number") from err
        if isinstance(v, bool) or not math.isfinite(values[k]):
            raise ValueError(f"solver.stop.{k}={v!r} (rule {name!r}) must be a finite number "
                             f"(a NaN or inf {k} stops every solve at once, or none, "
                             "silently)")
        if k in _TARGETS and values[k] < 0:
            raise ValueError(f"solver.stop.{k}={v!r} (rule {name!r}) must be >= 0: costs and "
                             "plan qualities are >= 0, so a negative target is never met (every "
                             "solve runs to its cap); for no early stop use solver/stop=converge")
    rule = cls(**values)
    _check_rhobeg_by_start(dict(cfg), name)
    return rule


#: the fields of the built-in rules that are targets on a cost or a plan quality (>= 0)
_TARGETS = ("f_target", "threshold", "quality_max", "cost_max")


def _check_rhobeg_by_start(cfg: Mapping[str, Any], name: str) -> None:
    """``rhobeg_by_start`` (converge): each start's radius a number in [rhoend, inf)."""
    by_start = cfg.get("rhobeg_by_start")
    if by_start is None:
        return
    if not isinstance(by_start, Mapping):
        raise ValueError(f"solver.stop.rhobeg_by_start={by_start!r} must map start names to "
                         "initial trust radii, e.g. {<start>: 0.27, <other start>: 0.07}")
    if name != "converge" and by_start:
        raise ValueError(f"solver.stop.rhobeg_by_start is read by the converge rule only, not "
                         f"by {name!r}; drop it or use solver/stop=converge")
    rhoend = float(cfg.get("rhoend", 0.0))
    for start, v in by_start.items():
        try:
            r = float(v)
        except (TypeError, ValueError):
            r = math.nan
        if isinstance(v, bool) or not math.isfinite(r) or r <= 0 or r < rhoend:
            raise ValueError(f"solver.stop.rhobeg_by_start.{start}={v!r} must be a number >= "
                             f"solver.stop.rhoend={rhoend:g} (> 0): the initial trust radius of "
                             f"the {start!r} start, in the solver's scaled units (the radius "
                             "only shrinks, from rhobeg to rhoend)")


def stop_rule_config(rule: StopRule) -> dict:
    """The config dict of a built-in rule (inverse of :func:`make_stop_rule`)."""
    for name, cls in STOP_RULES.items():
        if type(rule) is cls:
            return {"rule": name, **asdict(rule)}
    raise TypeError(f"{type(rule).__name__} is not a built-in stop rule")


def start_solver_overrides(stop_cfg: Mapping[str, Any] | None, start: str,
                           starts: Collection[str] | None = None) -> dict:
    """Solver overrides for one start: the ``converge`` rule's ``rhobeg`` matched to it.

    A ``converge`` config may hold ``rhobeg_by_start: {<start>: 0.1, <other>: 0.02, ...}``:
    the initial trust radius matched to each start's typical distance from the optimum
    (one rule for every start; only the radius follows the start). Any other rule, or a
    start not in the map, keeps the config as it is (``{}``). The rules know no start
    names: the builder passes them (``starts``, the warm-start registry's
    :data:`~torchrl_warmstart.mpc.warmstart.WARMSTARTS`), and a map key that is none of
    them is refused (a misspelt start would silently keep the default radius).

    Raises:
        ValueError: a ``rhobeg_by_start`` key that is not one of ``starts``.

    Examples:
        >>> cfg = {"rule": "converge", "rhobeg": 0.1, "rhoend": 0.01,
        ...        "rhobeg_by_start": {"b": 0.02}}
        >>> start_solver_overrides(cfg, "b", starts=("a", "b"))["stop"]["rhobeg"]
        0.02
        >>> start_solver_overrides(cfg, "a")
        {}
        >>> start_solver_overrides(cfg, "a", starts=("a", "c"))
        Traceback (most recent call last):
        ...
        ValueError: solver.stop.rhobeg_by_start.b: 'b' is not a start name; the map is keyed by ('a', 'c')
    """
    if not stop_cfg or not isinstance(stop_cfg, Mapping) or stop_cfg.get("rule") != "converge":
        return {}
    by_start = stop_cfg.get("rhobeg_by_start") or {}
    if starts is not None:
        for key in by_start:
            if key not in starts:
                raise ValueError(f"solver.stop.rhobeg_by_start.{key}: {key!r} is not a start "
                                 f"name; the map is keyed by {tuple(starts)}")
    if start not in by_start:
        return {}
    return {"stop": {**dict(stop_cfg), "rhobeg": float(by_start[start])}}
