"""The ``hybrid.json`` document of a hybrid analysis (``teleop-mj hybrid``; keys in docs/contract.md).

Matrices are ``{h11, h12, h21, h22}``, each ``{re: [...], im: [...]}`` over the frequencies; non-finite
numbers (e.g. η where H̄12 H̄21 = 0) are written as None (JSON null).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from teleop_mj.analysis.hybrid import HybridAnalysis

__all__ = ["ENTRIES", "hybrid_report"]

#: The entry names of a 2x2 hybrid matrix, row by row.
ENTRIES = ("h11", "h12", "h21", "h22")


def _finite(values: np.ndarray) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in np.asarray(values, dtype=float).ravel()]


def _complex(values: np.ndarray) -> dict[str, list[float | None]]:
    values = np.asarray(values)
    return {"re": _finite(values.real), "im": _finite(values.imag)}


def _matrix(h: np.ndarray) -> dict[str, Any]:
    return {name: _complex(h[:, i // 2, i % 2]) for i, name in enumerate(ENTRIES)}


def hybrid_report(result: HybridAnalysis, identification: Any | None = None) -> dict[str, Any]:
    """The ``hybrid.json`` document (plain JSON types; non-finite numbers as None)."""
    lw = result.llewellyn
    doc: dict[str, Any] = {
        "frequency_hz": _finite(result.frequency_hz),
        "lawrence": _matrix(result.lawrence),
        "hannaford": _matrix(result.hannaford),
        "zt": _complex(result.zt),
        "llewellyn": {
            "eta": _finite(lw.eta),
            "eta_min": float(lw.eta_min) if math.isfinite(lw.eta_min) else None,
            "absolutely_stable": bool(lw.absolutely_stable),
        },
    }
    if identification is not None:
        ident = identification
        doc["identified"] = _matrix(ident.lawrence) | {
            "frequency_hz": _finite(ident.frequency_hz),
            "condition": _finite(ident.condition),
            "error_continuous": _finite(ident.error),
            "error_discrete": _finite(ident.error_discrete),
            "residual": float(ident.residual),
            "terminations": dataclasses.asdict(ident.terminations),
        }
    return doc
