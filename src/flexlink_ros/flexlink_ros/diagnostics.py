"""``/diagnostics`` statuses and the timing statistics the nodes report in them."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue


def diagnostic_status(
    name: str,
    level: int | bytes,
    message: str,
    values: dict[str, Any],
    hardware_id: str = "flexlink",
) -> DiagnosticStatus:
    """Return a ``diagnostic_msgs/DiagnosticStatus`` with ``values`` as key/value strings.

    ``level`` is ``DiagnosticStatus.OK``/``WARN``/``ERROR`` (bytes) or the same as an int.
    """
    return DiagnosticStatus(
        level=level if isinstance(level, bytes) else bytes([level]),
        name=name,
        message=message,
        hardware_id=hardware_id,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
    )


def percentiles_us(samples_s: Sequence[float] | np.ndarray) -> dict[str, float]:
    """Return ``{"p50", "p99", "max", "n"}`` of ``samples_s`` [s] in microseconds (NaN ignored).

    An empty sample gives NaN statistics and ``n = 0``.
    """
    arr = np.asarray(samples_s, dtype=float)
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        return {"p50": math.nan, "p99": math.nan, "max": math.nan, "n": 0}
    p50, p99 = np.percentile(arr, [50.0, 99.0])
    return {
        "p50": float(p50) * 1e6,
        "p99": float(p99) * 1e6,
        "max": float(arr.max()) * 1e6,
        "n": int(arr.size),
    }
