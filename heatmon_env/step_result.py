"""What one control period of the world produced (:class:`StepResult`), apart from
:mod:`heatmon_env.world` so that every period path (fused, neighbour, step by step) can
return it without importing the world."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

F = NDArray[np.float64]


@dataclass
class StepResult:
    """What one control period produced."""

    cost: float  # integral of xi^T H xi over the period
    cbf_min: dict[str, F]  # minimum barrier value over the period, per barrier row
    interventions: NDArray[np.int64]  # (N,) physics steps whose input the QP changed
    qp_failures: int  # robot-steps whose QP had no solution (least violation or brake)
    #: per measured kind (collision, boundary, no_fly), the smallest true distance at the
    #: end of the period's physics steps (:mod:`heatmon_env.safety.monitor`) [m]
    min_distance: dict[str, float] = field(default_factory=dict)
    #: per measured kind, the (physics step, element) pairs that violated the safe set
    violations: dict[str, int] = field(default_factory=dict)
