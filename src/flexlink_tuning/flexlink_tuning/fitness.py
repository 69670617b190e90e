"""The eq. 4.2 fitness: :mod:`flexlink_control.fitness`, under the name the tuner always used.

The one implementation lives in ``flexlink_control`` next to the step metrics (``flexlink
report`` scores recorded episodes with it without depending on the tuner); this module
re-exports it, so ``flexlink_tuning.fitness.mise_fitness`` and the rest stay.
"""

from __future__ import annotations

from flexlink_control.fitness import (
    OVERSHOOT_WEIGHT,
    UNDERSHOOT_WEIGHT,
    FitnessError,
    first_unsafe_tick,
    mise_fitness,
    penalized_fitness,
)

__all__ = [
    "OVERSHOOT_WEIGHT",
    "UNDERSHOOT_WEIGHT",
    "FitnessError",
    "first_unsafe_tick",
    "mise_fitness",
    "penalized_fitness",
]
