"""The same counts on every x86-64 CPU: numpy's vector dispatch pinned at AVX2 (X86_V3).

A closed loop of thousands of MPC steps amplifies one ulp into a different evaluation
count. numpy picks its ufunc loops (``sin``, ``cos``, ``exp``, ...) by the CPU it runs on,
and its AVX-512 loops round differently from its AVX2 loops: on an AVX-512 machine the
README's example printed ``2553 steps, 40.7 evaluations per step`` against ``2472 steps,
41.1`` on an AVX2 machine, with the same code and seed. With the dispatch pinned at
X86_V3 both print the README's digits.

:func:`pin_numpy_simd` runs when the package is imported (``torchrl_warmstart/__init__.py``),
before numpy is: it sets ``NPY_DISABLE_CPU_FEATURES`` for numpy's targets above X86_V3
(unless the user set that variable, or ``TORCHRL_WARMSTART_NATIVE_SIMD=1`` asks for the
machine's own dispatch). Worker processes inherit the variable. On other architectures
it does nothing. If numpy was imported first, the pin cannot act in this process, and
it is not set for its workers either (one dispatch per run); the result's metadata says so (:func:`numpy_simd`, in :func:`~torchrl_warmstart.infra.run_info.cpu_signature`).

Examples:
    >>> from torchrl_warmstart.infra.simd import numpy_simd
    >>> sorted(numpy_simd())
    ['dispatch', 'pinned', 'reason']
"""
from __future__ import annotations

import os
import platform
import sys
from typing import Any

__all__ = ["pin_numpy_simd", "numpy_simd", "PINNED_OFF", "NATIVE_ENV"]

#: numpy's dispatch targets above X86_V3 (AVX2 + FMA3); names the machine lacks are ignored
PINNED_OFF = ("X86_V4", "AVX512_ICL", "AVX512_SPR")
#: set to 1 to keep numpy's native dispatch (faster on some AVX-512 machines; other digits)
NATIVE_ENV = "TORCHRL_WARMSTART_NATIVE_SIMD"

_state = {"pinned": False, "reason": "not attempted"}


def pin_numpy_simd() -> bool:
    """Pins numpy's dispatch at X86_V3 for this process and its children, if it still can.

    Returns:
        ``True`` if this call set ``NPY_DISABLE_CPU_FEATURES``.
    """
    if platform.machine().lower() not in ("x86_64", "amd64"):
        _state.update(pinned=False, reason=f"not x86-64 ({platform.machine()})")
        return False
    if os.environ.get(NATIVE_ENV, "") not in ("", "0"):
        _state.update(pinned=False, reason=f"{NATIVE_ENV} is set: native dispatch")
        return False
    if "NPY_DISABLE_CPU_FEATURES" in os.environ:
        _state.update(pinned=False, reason="NPY_DISABLE_CPU_FEATURES set by the user")
        return False
    if "numpy" in sys.modules:  # too late; its children stay native too (one dispatch per run)
        _state.update(pinned=False, reason="numpy was imported before torchrl_warmstart")
        return False
    os.environ["NPY_DISABLE_CPU_FEATURES"] = ",".join(PINNED_OFF)
    _state.update(pinned=True, reason="X86_V3")
    return True


def numpy_simd() -> dict[str, Any]:
    """numpy's dispatch targets in effect in this process, and whether the pin holds.

    Returns:
        ``{"dispatch": [...], "pinned": bool, "reason": str}``.
    """
    try:
        from numpy._core import _multiarray_umath as mu
        feats, targets = mu.__cpu_features__, mu.__cpu_dispatch__
    except (ImportError, AttributeError):  # pragma: no cover - older numpy
        return {"dispatch": [], "pinned": False, "reason": "numpy without dispatch info"}
    active = [t for t in targets if feats.get(t)]
    pinned = not any(t in active for t in PINNED_OFF)
    reason = _state["reason"] if _state["reason"] != "not attempted" else "pin not run"
    return {"dispatch": active, "pinned": pinned, "reason": reason}
