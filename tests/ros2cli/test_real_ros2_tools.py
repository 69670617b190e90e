"""The workspace as a ROS user sees it: the real ``ros2`` command line and ``ros2 launch``.

ros2cli and launch are not on PyPI. When a separate venv with them exists (built by the
project's checking tool into ``$HOME/.cache/flexlink-ros2cli``, or ``FLEXLINK_ROS2CLI_ROOT``),
these tests build the workspace once into their own build/install base with that venv's colcon
and drive it with ``ros2 pkg``, ``ros2 interface``, ``ros2 launch``, ``ros2 topic`` and
``ros2 param``, exactly as on a full ROS install. Without that venv it is skipped: a user's
clone does not need it. ``.ci/run`` builds it (``../shared/tools/ros2cli/setup.sh``) and sets
``FLEXLINK_REQUIRE_ROS2CLI=1``: then a missing venv fails instead of skipping.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
from pathlib import Path

import pytest
import yaml
from flexlink_sim.params import load_preset

ROOT = Path(__file__).resolve().parents[2]
VERIFY_ROOT = Path(
    os.environ.get("FLEXLINK_ROS2CLI_ROOT", Path.home() / ".cache" / "flexlink-ros2cli")
)

REQUIRED = os.environ.get("FLEXLINK_REQUIRE_ROS2CLI") == "1"

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not REQUIRED and not (VERIFY_ROOT / "env.sh").exists(),
        reason=f"no ros2cli venv at {VERIFY_ROOT} (optional; see docs/graph.md)",
    ),
]


def test_the_ros2cli_venv_is_there() -> None:
    """Under CI (FLEXLINK_REQUIRE_ROS2CLI=1) the tool venv must exist; else this is skipped."""
    assert (VERIFY_ROOT / "env.sh").exists(), f"no ros2cli venv at {VERIFY_ROOT}"


BUILD_SCRIPT = r"""
set -eo pipefail
source "$VERIFY_ROOT/env.sh"
# What rosdep would install on a full ROS install (package.xml exec_depends python3-scipy, ...),
# at the versions of the project's lock.
python -c "import scipy, yaml, psutil" 2>/dev/null || \
  pip install -q --disable-pip-version-check \
  $(sed -n 's/^\(scipy\|pyyaml\|psutil\)==\([^ ]*\).*/\1==\2/p' "$REPO/requirements/lock.txt") \
  2>&1 \
  | grep -v '^WARNING: Location' || true
cd "$REPO"
colcon_build --base-paths src --build-base "$WORK/build" --install-base "$WORK/install" \
  --event-handlers console_direct- > "$WORK/colcon.log" 2>&1 \
  || { tail -30 "$WORK/colcon.log"; exit 1; }
"""


def _base_env(work: Path) -> dict[str, str]:
    """The environment of a script: the ros2cli venv's, nothing of this test process's ROS."""
    return {
        "HOME": str(Path.home()),
        "PATH": "/usr/local/bin:/usr/bin:/bin",
        "VERIFY_ROOT": str(VERIFY_ROOT),
        "REPO": str(ROOT),
        "WORK": str(work),
        "ROS_DOMAIN_ID": os.environ["ROS_DOMAIN_ID"],
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }


@pytest.fixture(scope="module")
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The workspace built once with the ros2cli venv's colcon (flexlink_msgs' C/C++ type
    support: ~1 min on an idle 2-core machine, 6-8 min when six other test runs share it)."""
    work = tmp_path_factory.mktemp("ros2ws")
    result = subprocess.run(
        ["bash", "-c", BUILD_SCRIPT],
        env=_base_env(work),
        capture_output=True,
        text=True,
        timeout=1080,
        check=False,
    )
    assert result.returncode == 0, (result.stdout + result.stderr)[-4000:]
    return work / "install"


def _run(script: str, work: Path, install: Path, timeout_s: float) -> str:
    """Run ``script`` (bash) with the built workspace; return its output (asserted exit 0).

    The launch it starts runs in its own session: it is never left behind, whatever happened.
    """
    env = {**_base_env(work), "INSTALL": str(install)}
    try:
        result = subprocess.run(
            ["bash", "-c", script],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout_s,
            check=False,
        )
    finally:
        pid_file = work / "launch.pid"
        if pid_file.exists():
            with contextlib.suppress(ProcessLookupError, ValueError):
                os.killpg(int(pid_file.read_text()), signal.SIGKILL)
        subprocess.run(
            ["bash", "-c", 'source "$VERIFY_ROOT/env.sh"; ros2 daemon stop'],
            env=env,
            capture_output=True,
            timeout=60,
            check=False,
        )
    out = result.stdout + result.stderr
    assert result.returncode == 0, out[-4000:]
    return out


#: The end of every launch script: stop the launch with SIGINT (it must end within 10 s).
STOP_LAUNCH = r"""kill -INT -- -$LAUNCH
for _ in $(seq 40); do kill -0 $LAUNCH 2>/dev/null || break; sleep 0.25; done
kill -0 $LAUNCH 2>/dev/null && { echo "launch still running 10 s after SIGINT"; exit 1; }
trap - EXIT
ros2 daemon stop >/dev/null 2>&1 || true
echo "== done"
"""


SCRIPT = (
    r"""
set -eo pipefail
source "$VERIFY_ROOT/env.sh"
source "$INSTALL/setup.bash"
echo "== executables"; ros2 pkg executables flexlink_sim; ros2 pkg executables flexlink_control
echo "== interface"; ros2 interface show flexlink_msgs/msg/EncoderReading
cd "$WORK"
setsid ros2 launch flexlink_bringup sim.launch.py record:=false continuous:=false \
  > "$WORK/launch.log" 2>&1 &
LAUNCH=$!
echo $LAUNCH > "$WORK/launch.pid"
trap 'kill -INT -- -$LAUNCH 2>/dev/null || true; ros2 daemon stop >/dev/null 2>&1 || true' EXIT
for _ in $(seq 60); do
  ros2 topic list 2>/dev/null | grep -q '^/flexlink/encoder$' && break; sleep 0.5
done
echo "== topics"; ros2 topic list
echo "== plant middleware"  # the launch gives the nodes flexlink's Fast DDS profile
PLANT=$(pgrep -s "$LAUNCH" -f "flexlink_sim/plant --ros-args" | head -1)
tr '\0' '\n' < "/proc/$PLANT/environ" | grep '^FASTRTPS_DEFAULT_PROFILES_FILE='
echo "== episode"
timeout 60 ros2 service call /flexlink/plant/reset_episode flexlink_msgs/srv/ResetEpisode \
  "{initial_hub_angle_rad: 0.0, setpoint_rad: 0.5, duration_s: 3.0}"
# the echo subscribes before the episode starts (a loaded machine starts a ros2 command slowly)
subs() { ros2 topic info /flexlink/encoder 2>/dev/null | sed -n 's/^Subscription count: //p' \
  || true; }
BASE=$(subs)
timeout 300 ros2 topic echo --once /flexlink/encoder flexlink_msgs/msg/EncoderReading \
  > "$WORK/echo.log" 2>&1 &
ECHO=$!
for _ in $(seq 120); do [[ $(subs) -gt ${BASE:-0} ]] && break; sleep 0.5; done
timeout 300 ros2 service call /flexlink/plant/run_episode flexlink_msgs/srv/RunEpisode \
  "{duration_s: 3.0}" > "$WORK/run_episode.log" 2>&1 &
RUN=$!
echo "== echo"; wait $ECHO; cat "$WORK/echo.log"
wait $RUN; cat "$WORK/run_episode.log"
for _ in $(seq 20); do timeout 60 ros2 param get /flexlink/controller kp && break; sleep 0.5; done
echo "== param set out of range"; timeout 60 ros2 param set /flexlink/controller kp 1000.0 || true
echo "== param set in range"; timeout 60 ros2 param set /flexlink/controller kp 12.5
timeout 60 ros2 param get /flexlink/controller kp
"""
    + STOP_LAUNCH
)


# A hang guard, not a speed check; the first of these tests also builds the workspace (`install`)
@pytest.mark.timeout(2100)
def test_ros2_run_launch_topic_param(tmp_path: Path, install: Path) -> None:
    out = _run(SCRIPT, tmp_path, install, 900)
    assert "flexlink_sim plant" in out and "flexlink_sim amplifier" in out
    assert "flexlink_control controller" in out
    assert "float64 angle_rad" in out
    assert "/flexlink/encoder" in out and "/flexlink/motor_drive" in out
    # the launch's default preset is flexlink up's (quanser_stage2): its motor-shaft encoder
    counts = load_preset("quanser_stage2").encoder.counts_per_rev
    assert f"counts_per_rev: {counts}" in out, out[-4000:]
    profile = install / "flexlink_bringup" / "share" / "flexlink_bringup" / "config"
    assert f"FASTRTPS_DEFAULT_PROFILES_FILE={profile / 'fastdds.xml'}" in out
    assert "success=True" in out and "ticks=3000" in out
    gains = yaml.safe_load((ROOT / "config" / "gains" / "quanser_stage2_ga.yaml").read_text())
    kp = gains["/flexlink/controller"]["ros__parameters"]["kp"]
    assert f"Double value is: {kp}" in out, out[-4000:]  # the launch's default gains
    assert "Setting parameter failed" in out
    assert "Set parameter successful" in out and "Double value is: 12.5" in out


CONTINUOUS_SCRIPT = (
    r"""
set -eo pipefail
source "$VERIFY_ROOT/env.sh"
source "$INSTALL/setup.bash"
cd "$WORK"
# the default: continuous, streaming from start-up, no service call
setsid ros2 launch flexlink_bringup sim.launch.py record:=false > "$WORK/launch.log" 2>&1 &
LAUNCH=$!
echo $LAUNCH > "$WORK/launch.pid"
trap 'kill -INT -- -$LAUNCH 2>/dev/null || true; ros2 daemon stop >/dev/null 2>&1 || true' EXIT
for _ in $(seq 120); do
  ros2 topic list 2>/dev/null | grep -q '^/flexlink/encoder$' && break; sleep 0.5
done
# a Python command can take over 10 s to start on a busy machine (a run in CI printed
# nothing within 10 and 12 s): each reading command is tried again until it printed
echo "== hz"
for attempt in 1 2 3; do
  timeout -s INT 15 ros2 topic hz /flexlink/encoder --window 500 2>&1 | grep 'average rate' \
    && break
done
# the plant's own rate: ticks over their stamps (a busy echo may drop messages, not change them)
for attempt in 1 2 3; do
  timeout -s INT 15 ros2 topic echo /flexlink/encoder flexlink_msgs/msg/EncoderReading --csv \
    > "$WORK/stamps.csv" 2>/dev/null || true
  [ "$(wc -l < "$WORK/stamps.csv")" -ge 1000 ] && break  # over 1 s of readings
done
echo "== stamps: $(wc -l < "$WORK/stamps.csv") readings"
# the moves are not about the watchdog (tests/nodes/test_continuous.py, MOVE_WATCHDOG_S): a
# busy machine stalls the graph past the default 10 ms and the latched trip stops the move
timeout 60 ros2 param set /flexlink/amplifier watchdog_timeout_s 0.1 || true
for attempt in 1 2 3; do
  # re-enable first: on a busy machine a stall may have tripped the 10 ms watchdog
  timeout 30 ros2 service call /flexlink/amplifier/enable std_srvs/srv/SetBool "{data: true}" \
    > /dev/null || true
  echo "== param set"; timeout 30 ros2 param set /flexlink/controller theta_d 0.3 || true
  sleep 4
  echo "== echo"
  # || true: on a busy machine the command printed its message but had not exited when its
  # timeout came (exit 124 ended the script); the printed message is what is checked
  timeout 20 ros2 topic echo --once /flexlink/encoder flexlink_msgs/msg/EncoderReading \
    | tee "$WORK/echo.txt" || true
  awk '/angle_rad:/ { d = $2 - 0.3; if (d < 0) d = -d; exit !(d <= 0.006) }' "$WORK/echo.txt" \
    && break
done
for attempt in 1 2 3; do
  # again after a watchdog trip (a stall of a busy machine trips the 10 ms watchdog, which
  # latches until re-enabled: the hub then stays where it is and the move times out)
  echo "== action"
  timeout 30 ros2 service call /flexlink/amplifier/enable std_srvs/srv/SetBool "{data: true}" \
    > /dev/null || true
  timeout 60 ros2 action send_goal /flexlink/controller/move_hub flexlink_msgs/action/MoveHub \
    "{target_angle_rad: 0.5, tolerance_rad: 0.0, timeout_s: 20.0}" | tee "$WORK/action.txt" \
    || true
  grep -q "settled: true" "$WORK/action.txt" && break
done
"""
    + STOP_LAUNCH
)


# A hang guard, not a speed check; the first of these tests also builds the workspace (`install`)
@pytest.mark.timeout(2100)
def test_ros2_launch_continuous_param_echo_action(tmp_path: Path, install: Path) -> None:
    """The default launch streams at 1 kHz; ros2 param set and ros2 action send_goal move it."""
    out = _run(CONTINUOUS_SCRIPT, tmp_path, install, 850)
    rates = [float(m) for m in re.findall(r"average rate: ([0-9.]+)", out)]
    assert rates, out[-4000:]
    # ros2 topic hz, a Python subscriber, under-counts when it falls behind on a busy machine
    # and over-counts when its queue then drains in a burst (1404 Hz once in CI): the readings
    # flow; the plant's rate is in its stamps (below)
    assert max(rates) > 0.0, rates
    rows = [ln.split(",") for ln in (tmp_path / "stamps.csv").read_text().splitlines()]
    # --csv: stamp sec, nanosec, frame_id, tick, counts, counts_per_rev, angle_rad
    ticks = [(int(r[3]), int(r[0]) * 1_000_000_000 + int(r[1])) for r in rows if len(r) >= 7]
    assert len(ticks) >= 2, rows[:5]
    (t0, s0), (t1, s1) = ticks[0], ticks[-1]
    assert s1 - s0 > 1e9, ticks[:3]  # more than 1 s of readings
    plant_hz = (t1 - t0) / ((s1 - s0) * 1e-9)
    assert 950.0 < plant_hz < 1050.0, (plant_hz, len(ticks))
    # the echoed readings' angle_rad (at the start of a line: not the action's
    # target_angle_rad / final_hub_angle_rad)
    angles = [float(m) for m in re.findall(r"^angle_rad: (-?[0-9.e-]+)$", out, re.MULTILINE)]
    assert angles and abs(angles[-1] - 0.3) <= 0.02 * 0.3, angles
    assert "Goal accepted" in out, out[-4000:]
    # the last move's result (earlier ones ended by a watchdog trip): settled at the target.
    # A goal retried after a trip starts at the target: its default tolerance is the floor
    # (3 mrad), not 2 % of a zero step (one count, which the arm does not hold: such moves
    # timed out "still moving" at the target in 2 of 4 runs; issue 20).
    last = out[out.rindex("Result:") :]
    final = re.search(r"final_hub_angle_rad: (-?[0-9.e-]+)", last)
    assert final is not None and abs(float(final.group(1)) - 0.5) <= 0.02 * 0.5, last
    assert "settled: true" in last and "SUCCEEDED" in last, out[-4000:]
    settling = re.search(r"\n\s*settling_time_s: ([0-9.e-]+)\n", last)  # NaN without a step
    assert settling is None or 0.0 < float(settling.group(1)) < 20.0, last


PARAMS_SCRIPT = (
    r"""
set -eo pipefail
source "$VERIFY_ROOT/env.sh"
source "$INSTALL/setup.bash"
cd "$WORK"
setsid ros2 launch flexlink_bringup sim.launch.py mode:=lockstep model:=fem preset:=link1 \
  gains:="$REPO/config/gains/thesis_ga.yaml" runs_dir:="$WORK/runs" > "$WORK/launch.log" 2>&1 &
LAUNCH=$!
echo $LAUNCH > "$WORK/launch.pid"
trap 'kill -INT -- -$LAUNCH 2>/dev/null || true; ros2 daemon stop >/dev/null 2>&1 || true' EXIT
# each node's parameters as it runs with them (tried until the node answers)
for node in plant amplifier controller recorder; do
  for _ in $(seq 120); do
    timeout 60 ros2 param dump "/flexlink/$node" > "$WORK/$node.yaml" 2>/dev/null && break
    sleep 0.5
  done
done
for _ in $(seq 60); do [ -n "$(ls "$WORK/runs" 2>/dev/null)" ] && break; sleep 0.5; done
echo "== runs"; ls "$WORK/runs"
"""
    + STOP_LAUNCH
)


# A hang guard, not a speed check; the first of these tests also builds the workspace (`install`)
@pytest.mark.timeout(2100)
def test_ros2_launch_gives_the_nodes_flexlink_ups_parameters(tmp_path: Path, install: Path) -> None:
    """The launch's arguments reach the nodes as ``flexlink up``'s flags (write_overrides).

    Lockstep: plant mode, amplifier and controller on sim time, strict tick order; model,
    preset and gains; one nonzero graph_id; the recorder's bag in runs_dir under its own name.
    """
    out = _run(PARAMS_SCRIPT, tmp_path, install, 850)

    def params(node: str) -> dict:
        dump = yaml.safe_load((tmp_path / f"{node}.yaml").read_text())
        assert dump, (node, out[-4000:])
        return dump[f"/flexlink/{node}"]["ros__parameters"]

    plant, amplifier, controller = params("plant"), params("amplifier"), params("controller")
    assert (plant["mode"], plant["model"], plant["continuous"]) == ("lockstep", "fem", False)
    assert plant["preset"] == amplifier["preset"] == controller["preset"] == "link1"
    assert amplifier["use_sim_time"] is True and controller["use_sim_time"] is True
    assert controller["strict_tick_order"] is True and controller["continuous"] is False
    assert amplifier["thread_priority"] == controller["thread_priority"] == 0  # not continuous
    gains = yaml.safe_load((ROOT / "config" / "gains" / "thesis_ga.yaml").read_text())
    expected = gains["/flexlink/controller"]["ros__parameters"]
    assert {k: controller[k] for k in ("kp", "kd", "kf")} == {
        k: expected[k] for k in ("kp", "kd", "kf")
    }
    assert plant["graph_id"] == amplifier["graph_id"] == controller["graph_id"] != 0
    recorder = params("recorder")
    assert recorder["output_dir"] == str(tmp_path / "runs")
    assert (recorder["scenario"], recorder["bag_name"]) == ("lockstep_launch", "")
    bags = [p.name for p in (tmp_path / "runs").iterdir()]
    assert len(bags) == 1 and re.fullmatch(r"\d{8}_\d{6}_lockstep_launch", bags[0]), bags


def test_mcap_doctor_finds_no_error_in_a_bag(tmp_path: Path) -> None:
    """`pymcap-cli doctor` (the MCAP spec checker of the checking tool) finds no error."""
    doctor = VERIFY_ROOT / "mcapcli-venv" / "bin" / "pymcap-cli"
    if not doctor.is_file():
        pytest.skip(f"pymcap-cli not found at {doctor}")
    from flexlink_record.writer import BagWriter  # noqa: PLC0415
    from rclpy.serialization import serialize_message  # noqa: PLC0415
    from std_msgs.msg import String  # noqa: PLC0415

    with BagWriter(tmp_path / "bag") as bag:
        bag.add_run_metadata({"scenario": "doctor"})
        cid = bag.add_topic("/chatter", "std_msgs/msg/String")
        for j in range(2000):
            data = serialize_message(String(data=f"m{j}"))
            bag.write(cid, 1_700_000_000_000_000_000 + j * 1_000_000, data)
    out = subprocess.run(
        [str(doctor), "doctor", str(tmp_path / "bag" / "bag_0.mcap")],
        capture_output=True, text=True, timeout=120, env={**os.environ, "COLUMNS": "200"},
        check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr
    summary = out.stdout.strip().splitlines()[-1]
    assert "passed MCAP doctor checks" in summary or " 0 errors" in summary, out.stdout
