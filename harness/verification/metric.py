"""One judged number of a cross-check: what both cross-checks (component and coupled)
report, and what their exit code follows (every metric passes: 0, else 3)."""
from __future__ import annotations

import math


def metric(name: str, value, tolerance: float, reason: str = "", **extra) -> dict:
    """{"name", "value", "tolerance", "pass"[, "reason"], **extra}: passes when the value
    is a finite number at or below the tolerance (a missing value never passes)."""
    ok = value is not None and math.isfinite(value) and value <= tolerance
    m = {"name": name, "value": value, "tolerance": tolerance, "pass": bool(ok)}
    if reason:
        m["reason"] = reason
    m.update(extra)
    return m
