"""What an answer costs: the CPU a run needs for a given relative standard error of its flux.

A time average's standard error falls as one over the square root of the averaging time
(the batch means and the stage means both assume it), so a run that spent ``cost_s`` for a
relative error r would have spent cost_s (r / target)^2 for the error ``target``. With
target 0.10 this is the figure the cost work is judged by: "cost per answer", the CPU
seconds one flux at 10 % costs (docs/tradeoff.md).
"""
from __future__ import annotations

import math

#: the relative standard error "one answer" is quoted at
ANSWER_ERROR = 0.10


def cost_at_target(cost_s, flux, se, target: float = ANSWER_ERROR) -> float:
    """cost_s x (se / (target |flux|))^2 (s): the cost scaled to a standard error of
    ``target`` times the flux. NaN without a finite cost, a positive flux or a positive
    standard error."""
    vals = (cost_s, flux, se)
    if any(v is None or not math.isfinite(v) for v in vals) or flux <= 0 or se <= 0:
        return math.nan
    return float(cost_s) * (float(se) / (target * float(flux))) ** 2
