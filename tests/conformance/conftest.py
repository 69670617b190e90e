"""Plant implementations under test: (package, executable, parameters), one process each."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from plant_harness import PlantProcess, Probe

#: Every plant implementation must pass the suite. Add yours here.
IMPLEMENTATIONS: list[tuple[str, str, dict[str, object]]] = [
    ("flexlink_sim", "plant", {"mode": "realtime"}),
    (
        "flexlink_hardware",
        "driver",
        {"mode": "realtime", "board": "sim", "homing": "limit_switch", "node_name": "driver"},
    ),
]


@pytest.fixture(scope="module", params=IMPLEMENTATIONS, ids=lambda p: f"{p[0]}.{p[1]}")
def plant(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[tuple[PlantProcess, Probe]]:
    package, executable, params = request.param
    params = {**params, "mode": getattr(request.module, "MODE", "realtime")}
    node_name = str(params.pop("node_name", executable))
    proc = PlantProcess(package, executable, params, node_name)
    proc.start(tmp_path_factory.mktemp("plant"))
    probe = Probe(node_name, str(params["mode"]))
    try:
        try:
            probe.wait_ready(timeout_s=90.0)
        except TimeoutError as exc:
            raise AssertionError(f"{exc}\n--- plant log ---\n{proc.log()}") from exc
        yield proc, probe
    finally:
        probe.close()
        code = proc.stop()
        assert code == 0, f"{package} {executable} exited with {code}\n{proc.log()}"
