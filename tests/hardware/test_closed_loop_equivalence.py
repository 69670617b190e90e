"""The same closed-loop episode through the sim plant and through the driver on the sim board.

Graph per plant: plant (``flexlink_sim plant`` or ``flexlink_hardware driver``), the amplifier and
the controller with the thesis' GA gains (config/gains/thesis_ga.yaml), lockstep, a 2 s step to
theta_d = 0.5 rad. The step metrics (Table 4.1) of the hub angle and of the measured tip position
``L theta + y`` agree within 2 %. What differs on the way: the driver's DAC (12 bit: 2.4 mA of
drive per code), the calibrated strain offset and the reset by a servo move instead of setting the
state.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from flexlink_tuning.metrics import step_metrics
from plant_harness import PlantProcess, Probe, Recorded

pytestmark = [pytest.mark.graph, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
FILES = (
    "--params-file",
    str(ROOT / "config" / "graph.yaml"),
    "--params-file",
    str(ROOT / "config" / "gains" / "thesis_ga.yaml"),
)
L_M = 0.22
#: In lockstep the amplifier and controller run on the plant's /clock, as `flexlink up` and the
#: launch file set them: the amplifier's 10 ms watchdog then counts simulated time, so a slow tick
#: on a loaded machine cannot trip it.
LOCKSTEP_CLOCK = {"use_sim_time": True}
SETPOINT = 0.5


def _assert_alone(probe: Probe) -> None:
    """Fail clearly when another graph shares this ROS domain (cross-talk, not physics)."""
    names = [f"{ns.rstrip('/')}/{name}" for name, ns in probe.node.get_node_names_and_namespaces()]
    dup = sorted({x for x in names if names.count(x) > 1})
    pubs = probe.node.count_publishers("/flexlink/encoder")
    assert not dup and pubs == 1, (
        f"another graph shares ROS_DOMAIN_ID (duplicate nodes {dup}, {pubs} encoder publishers)"
    )


def _report(message: str, procs: list[PlantProcess], rec: Recorded) -> str:
    """``message``, each node's log and the newest /diagnostics of each node (for a failure)."""
    newest = {s.name: s for arr in rec.diagnostics for s in arr.status}
    diags = [
        f"{name} [{s.message}] " + " ".join(f"{kv.key}={kv.value}" for kv in s.values)
        for name, s in sorted(newest.items())
    ]
    return "\n".join([message, *(p.log() for p in procs), "--- /diagnostics ---", *diags])


def _episode(package: str, executable: str, params: dict, tmp: Path) -> dict[str, np.ndarray]:
    node = executable
    tmp = tmp / package  # one log directory per episode (the amplifier's and controller's logs
    tmp.mkdir()  # of the first episode are not overwritten by the second's)
    procs = [
        PlantProcess(package, executable, params, node, extra_args=FILES),
        PlantProcess(
            "flexlink_sim",
            "amplifier",
            LOCKSTEP_CLOCK,
            "amplifier",
            extra_args=FILES,
        ),
        PlantProcess(
            "flexlink_control",
            "controller",
            {**LOCKSTEP_CLOCK, "strict_tick_order": True},
            "controller",
            extra_args=FILES,
        ),
    ]
    for p in procs:
        p.start(tmp)
    probe = Probe(node, "lockstep")
    try:
        try:
            probe.wait_ready(90.0)
            n = probe.node
            probe.wait_for(
                lambda: (
                    n.count_subscribers("/flexlink/encoder") >= 2
                    and n.count_publishers("/flexlink/motor_drive") >= 2
                ),
                30.0,
                "controller and amplifier",
            )
        except TimeoutError as exc:
            raise AssertionError("\n".join([str(exc), *(p.log() for p in procs)])) from exc
        _assert_alone(probe)
        reset, run, rec = probe.episode(
            lambda j: None, theta0=0.0, setpoint=SETPOINT, duration_s=2.0, timeout_s=120.0
        )
        assert reset.success, _report(reset.message, procs, rec)
        assert run.success, _report(run.message, procs, rec)
        _assert_alone(probe)
    finally:
        probe.close()
        codes = [p.stop() for p in procs]
    assert codes == [0, 0, 0], "\n".join(p.log() for p in procs)
    stats = json.loads(run.message)
    enc = {m.tick: m.angle_rad for m in rec.encoder}
    sg = {m.tick: m.tip_deflection_m for m in rec.strain}
    ticks = np.array(sorted(set(enc) & set(sg)))
    # the probe is a best-effort listener (the controller gets every tick, resent if lost)
    assert len(ticks) >= 1900 and ticks[0] == 0, (
        f"{len(ticks)} ticks with both readings (encoder {len(enc)}, strain {len(sg)}), first "
        f"{ticks[:3].tolist()}, of {run.ticks}; resends {stats['resends']}"
    )
    theta = np.array([enc[t] for t in ticks])
    y = np.array([sg[t] for t in ticks])
    return {
        "tick": ticks,
        "t": ticks * 1e-3,
        "theta": theta,
        "tip": L_M * theta + y,
        "resends": np.array(stats["resends"]),  # kept for the report when a test fails
    }


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, np.ndarray]]:
    tmp = tmp_path_factory.mktemp("loop")
    return {
        # the thesis' link 1 on both (graph.yaml's plant default is the rig, quanser_stage2)
        "sim": _episode("flexlink_sim", "plant", {"mode": "lockstep", "preset": "link1"}, tmp),
        "driver": _episode(
            "flexlink_hardware",
            "driver",
            {
                "mode": "lockstep",
                "preset": "link1",
                "board": "sim",
                "homing": "none",
                "noise_seed": 0,
            },
            tmp,
        ),
    }


@pytest.mark.parametrize("signal,target", [("theta", SETPOINT), ("tip", L_M * SETPOINT)])
def test_step_metrics_agree_within_2_percent(runs, signal: str, target: float) -> None:
    m = {k: step_metrics(r["t"], r[signal], target) for k, r in runs.items()}
    a, b = m["sim"], m["driver"]
    report = {
        k: (getattr(a, k), getattr(b, k))
        for k in (
            "rise_time_s",
            "settling_time_s",
            "overshoot_pct",
            "undershoot_pct",
            "final_value",
        )
    }
    print(signal, report)
    for key in ("rise_time_s", "settling_time_s", "final_value"):
        va, vb = getattr(a, key), getattr(b, key)
        assert math.isfinite(va) and math.isfinite(vb), (key, report)
        assert abs(va - vb) <= 0.02 * abs(va), (key, report)
    # percentages of the step: within 2 % of the step size (they can be near zero)
    for key in ("overshoot_pct", "undershoot_pct"):
        assert abs(getattr(a, key) - getattr(b, key)) <= 2.0, (key, report)


def test_trajectories_agree_sample_by_sample(runs) -> None:
    a, b = runs["sim"], runs["driver"]
    common, ia, ib = np.intersect1d(a["tick"], b["tick"], return_indices=True)
    assert len(common) >= 1800
    # the hub angle within 2 % of the step at every tick both runs have
    assert np.max(np.abs(a["theta"][ia] - b["theta"][ib])) < 0.02 * SETPOINT
