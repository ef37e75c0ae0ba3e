"""Value checks run before any work: one place per entry point, errors that name the key.

The structured configs (:mod:`torchrl_warmstart.infra.config_schema`) check keys and types;
the problems check their own groups (``env``, ``solver``, ``expert``). What is left is
here: ranges of the generic training values (learning rates, discount, soft-update rate,
exploration noise, threads), flag combinations that mean nothing (``resume=true
overwrite=true``), the top-level keys of the ``evaluate`` / ``frontier`` configs, and
whether an output location can take the run's files at all (writable, enough room).

Each check raises :class:`~torchrl_warmstart.infra.errors.ConfigError` with the key, the value
and the fix, so that a bad value is refused in the first second, not after an hour of
expert data and behaviour cloning, and in this package's words, not torch's.

Examples:
    >>> check_train_values({"loss": {"gamma": 2.0}})
    Traceback (most recent call last):
    ...
    torchrl_warmstart.infra.errors.ConfigError: loss.gamma=2.0 must lie in [0, 1) ...
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable, Mapping

from torchrl_warmstart.infra.config_files import command_declaration
from torchrl_warmstart.infra.config_schema import REMOVED_KEYS, AblationConfig, LossConfig
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.io import check_output_location

__all__ = ["check_train_values", "check_ablation", "check_known_keys", "check_output_location", "check_threads",
           "positive_int", "nonnegative_float", "probability", "REMOVED_KEYS",
           "EVALUATE_KEYS", "EVALUATE_EXTRA_DEFAULTS", "FRONTIER_KEYS"]

#: what :func:`~torchrl_warmstart.evaluate.evaluate` takes besides ``conf/evaluate.yaml``'s
#: keys, and its default (``train`` passes ``verdict=False``: it writes its own)
EVALUATE_EXTRA_DEFAULTS = {"verdict": True}
#: the top-level keys of ``conf/evaluate.yaml`` (read from it) and of the dict
#: :func:`~torchrl_warmstart.evaluate.evaluate` takes
EVALUATE_KEYS = command_declaration("evaluate") + tuple(EVALUATE_EXTRA_DEFAULTS)
#: the top-level keys of ``conf/frontier.yaml`` (read from it)
FRONTIER_KEYS = command_declaration("frontier")


def _get(c: Mapping, key: str) -> Any:
    node: Any = c
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def _number(c: Mapping, key: str) -> float | None:
    v = _get(c, key)
    if v is None:
        return None
    if isinstance(v, bool):
        raise ConfigError(f"{key}={v!r} must be a number")
    try:
        out = float(v)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{key}={v!r} must be a number") from err
    if not math.isfinite(out):
        raise ConfigError(f"{key}={v!r} must be a finite number")
    return out


#: (key, low, high, low inclusive, high inclusive, why)
_RANGES = (
    ("loss.gamma", 0.0, 1.0, True, False, "the discount of the critic's TD target"),
    ("loss.tau", 0.0, 1.0, False, True, "the soft-update rate of the target networks"),
    ("loss.actor_lr", 0.0, math.inf, False, False, "a learning rate"),
    ("loss.critic_lr", 0.0, math.inf, False, False, "a learning rate"),
    ("bc.lr", 0.0, math.inf, False, False, "a learning rate"),
    ("collector.exploration_sigma_init", 0.0, math.inf, True, False,
     "a noise std in units of the control bounds"),
    ("collector.exploration_sigma_end", 0.0, math.inf, True, False,
     "a noise std in units of the control bounds"),
    ("collector.utd_ratio", 0.0, math.inf, False, False, "gradient updates per frame"),
    ("collector.init_random_frames", 0.0, math.inf, True, False, "a frame count"),
    ("collector.critic_warmup_frames", 0.0, math.inf, True, False, "a frame count"),
)


def _interval(lo: float, hi: float, lo_in: bool, hi_in: bool) -> str:
    if math.isinf(hi):
        return f"> {lo:g}" if not lo_in else f">= {lo:g}"
    return f"{'[' if lo_in else '('}{lo:g}, {hi:g}{']' if hi_in else ')'}"


def check_train_values(c: Mapping) -> None:
    """Ranges of the generic training values, and the run flags; raises :class:`ConfigError`.

    Checked: ``loss.gamma`` in [0, 1), ``loss.tau`` in (0, 1], learning rates > 0,
    exploration stds >= 0, ``collector.utd_ratio`` > 0, ``threads`` >= 1,
    ``data.lock_timeout_s`` >= 0 (or null), the removed ``device`` key, ``resume=true``
    with ``overwrite=true`` (refused: one continues the run, the other deletes it) and the
    ablation's loss settings (:func:`check_ablation`).

    Examples:
        >>> check_train_values({"loss": {"gamma": 0.9, "tau": 0.005}, "threads": 1})
        >>> check_train_values({"threads": 0})
        Traceback (most recent call last):
        ...
        torchrl_warmstart.infra.errors.ConfigError: threads=0 must be an integer >= 1 ...
    """
    for key, msg in REMOVED_KEYS.items():
        if key in c:
            raise ConfigError(f"{key}={c[key]!r}: {msg}")
    if c.get("resume") and c.get("overwrite"):
        raise ConfigError("resume=true and overwrite=true contradict each other (resume "
                          "continues the run in this directory, overwrite deletes it and "
                          "starts over); pass only one of them")
    for key, lo, hi, lo_in, hi_in, why in _RANGES:
        v = _number(c, key)
        if v is None:
            continue
        ok = (v >= lo if lo_in else v > lo) and (v <= hi if hi_in else v < hi)
        if not ok:
            raise ConfigError(f"{key}={_get(c, key)!r} must lie in "
                              f"{_interval(lo, hi, lo_in, hi_in)} ({why})")
    if "threads" in c:
        check_threads(c["threads"])
    timeout = _get(c, "data.lock_timeout_s")
    if timeout is not None and _number(c, "data.lock_timeout_s") < 0:  # type: ignore[operator]
        raise ConfigError(f"data.lock_timeout_s={timeout!r} must be >= 0 seconds (0: refuse at "
                          "once when another run collects into the same expert data directory) "
                          "or null (wait as long as it takes)")
    check_ablation(c)


def check_ablation(c: Mapping) -> None:
    """Refuses loss settings that the ablation would ignore, or that make its name untrue.

    - ``ablation.rl=false`` (``no_rl``) with ``loss.actor_objective=cost``: no fine-tuning
      runs, so the objective does nothing (the run would be reported as ``no_rl``);
    - ``ablation=self_supervised`` (no expert labels at all) with ``loss.dagger=true`` or
      ``ablation.bc=true``: the expert labels it is defined without;
    - ``loss.cost_transform=ratio`` with fine-tuning: the replay buffer holds no expert cost
      per state (only DAgger-labelled states are solved by the expert), so the ratio's
      reference is missing at the first update, after expert data and cloning.

    Examples:
        >>> check_ablation({"ablation": {"name": "no_rl", "bc": True, "rl": False},
        ...                 "loss": {"actor_objective": "critic"}})
        >>> check_ablation({"ablation": {"name": "self_supervised", "bc": False, "rl": True},
        ...                 "loss": {"actor_objective": "cost", "dagger": True}})
        Traceback (most recent call last):
        ...
        torchrl_warmstart.infra.errors.ConfigError: ablation=self_supervised uses no expert labels ...
    """
    ab, loss = _group(c, "ablation", AblationConfig), _group(c, "loss", LossConfig)
    name, rl = ab["name"], ab["rl"]
    if not rl and loss["actor_objective"] != "critic":
        raise ConfigError(f"ablation={name} does no fine-tuning (ablation.rl=false), so "
                          f"loss.actor_objective={loss['actor_objective']} would change nothing "
                          "and the run would be reported as behaviour cloning only; drop "
                          "loss.actor_objective, or use ablation=cost (BC, then fine-tuning on "
                          "the plan cost)")
    if name == "self_supervised" and (loss["dagger"] or ab["bc"]):
        what = " and ".join(k for k, on in (("loss.dagger=true", loss["dagger"]),
                                            ("ablation.bc=true", ab["bc"])) if on)
        raise ConfigError(f"ablation=self_supervised uses no expert labels at all, but {what} "
                          "trains on them, so the run would no longer be what its name says; "
                          "drop the override, or use ablation=cost (BC + the plan cost + "
                          "DAgger)")
    if rl and loss["actor_objective"] == "cost" and loss["cost_transform"] == "ratio":
        raise ConfigError("loss.cost_transform=ratio needs the expert's plan cost at every "
                          "replayed state, which the fine-tuning buffer does not hold (only "
                          "DAgger-labelled states are solved by the expert), so it would fail "
                          "at the first update after expert data and cloning; use "
                          "loss.cost_transform=log (the default)")


def _group(c: Mapping, key: str, schema: type) -> dict:
    """``c[key]`` over its structured config's defaults (each written once, in the schema),
    so that a partial config is checked as the run would see it."""
    return {**dataclasses.asdict(schema()), **(c.get(key) or {})}


def check_threads(value: Any) -> int:
    """``threads`` (torch intra-op threads) as an int >= 1, else :class:`ConfigError`.

    Examples:
        >>> check_threads(2)
        2
    """
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"threads={value!r} must be an integer >= 1 (torch intra-op threads; "
                          "1 keeps parallel jobs from oversubscribing the cores)")
    return value


# ----------------------------------------------------------------------------- argparse types
def positive_int(text: str) -> int:
    """argparse ``type=``: an integer >= 1 (argparse names the option in its error).

    Examples:
        >>> positive_int("3")
        3
    """
    import argparse

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} must be >= 1")
    return v


def nonnegative_float(text: str) -> float:
    """argparse ``type=``: a finite number >= 0.

    Examples:
        >>> nonnegative_float("1e-5")
        1e-05
    """
    import argparse

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"{text} must be a finite number >= 0")
    return v


def probability(text: str) -> float:
    """argparse ``type=``: a quantile in [0, 1].

    Examples:
        >>> probability("0.5")
        0.5
    """
    import argparse

    v = nonnegative_float(text)
    if v > 1:
        raise argparse.ArgumentTypeError(f"{text} must lie in [0, 1] (a quantile)")
    return v


def check_known_keys(c: Mapping, allowed: Iterable[str], command: str) -> None:
    """Refuses top-level keys a command does not read (``evaluate +bogus=1``).

    Examples:
        >>> check_known_keys({"tracks": [], "bogus": 1}, ("tracks",), "evaluate")
        Traceback (most recent call last):
        ...
        torchrl_warmstart.infra.errors.ConfigError: unknown config key(s) ['bogus'] for evaluate ...
    """
    allowed = tuple(allowed)
    unknown = sorted(str(k) for k in c if k not in allowed and k != "hydra")
    if unknown:
        raise ConfigError(f"unknown config key(s) {unknown} for {command} (a typo, or a key "
                          f"of another command?); {command} reads: {sorted(allowed)}")


