"""Table 4.1 step metrics: :mod:`flexlink_control.metrics`, under the name the tuner always used.

The one implementation lives in ``flexlink_control`` (the controller's ``move_hub`` action reports
the same metrics); this module re-exports it, so ``flexlink_tuning.metrics.step_metrics`` stays.
"""

from __future__ import annotations

from flexlink_control.metrics import MetricsError, StepMetrics, step_metrics

__all__ = ["MetricsError", "StepMetrics", "step_metrics"]
