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

Configs (``conf/solver/stop/*.yaml``) are dicts with a ``rule`` key, built by
:func:`make_stop_rule`.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Mapping, Protocol, runtime_checkable

__all__ = ["StopRule", "NoStop", "QualityBelow", "CostBelow", "QualityAndCost", "STOP_RULES",
           "make_stop_rule", "stop_rule_config"]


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


#: config name (``rule:``) -> class
STOP_RULES = {"none": NoStop, "quality_below": QualityBelow, "cost_below": CostBelow,
              "quality_and_cost": QualityAndCost}


def make_stop_rule(cfg: Mapping[str, Any] | StopRule | None) -> StopRule:
    """A stop rule from a config ``{"rule": name, **fields}`` (or a rule, returned as is).

    Unknown keys are ignored when they are documentation (``calibration``, ``note``).

    Raises:
        ValueError: an unknown rule name or a missing / unknown field, naming the allowed ones.

    Examples:
        >>> make_stop_rule({"rule": "quality_below", "threshold": 0.1})
        QualityBelow(threshold=0.1)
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
    for doc in ("calibration", "note"):
        c.pop(doc, None)
    cls = STOP_RULES[name]
    fields = set(cls.__dataclass_fields__)
    unknown = sorted(set(c) - fields)
    missing = sorted(fields - set(c))
    if unknown or missing:
        raise ValueError(f"solver.stop (rule {name!r}) takes exactly {sorted(fields)}; "
                         f"unknown: {unknown}, missing: {missing}")
    return cls(**{k: float(v) for k, v in c.items()})


def stop_rule_config(rule: StopRule) -> dict:
    """The config dict of a built-in rule (inverse of :func:`make_stop_rule`)."""
    for name, cls in STOP_RULES.items():
        if type(rule) is cls:
            return {"rule": name, **asdict(rule)}
    raise TypeError(f"{type(rule).__name__} is not a built-in stop rule")
