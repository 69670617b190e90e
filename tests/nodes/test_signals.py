"""Issue 21, reproduction 4: SIGINT/SIGTERM at any moment end ``flexlink up`` within 2 s, cleanly.

Real processes. ``flexlink up`` (realtime, 2 s episode, children's output shown so that their
tracebacks would be seen too) gets SIGINT or SIGTERM at a random instant between its start and
the end of its episode: start-up (imports, the discovery wait, the children starting), the
graph coming up, the episode, the shutdown. Every run must end within 2 s of the signal, exit
130 (SIGINT) or 143 (SIGTERM), print no traceback and leave no child behind. The instants are
drawn from a seeded generator (printed on failure) so that a failing run can be repeated.

A background job of a script (``cmd &``) inherits SIGINT ignored; it must still stop on
``kill -INT``. A second signal forces the exit.
"""

from __future__ import annotations

import os
import random
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

pytestmark = pytest.mark.graph

#: Runs at random instants (the issue asks for 20).
RUNS = 20

#: Instants are drawn from [start_s, run_s]: run_s is the wall time of one run without a
#: signal, measured first (start-up alone took 3-10 s here, depending on the machine's load);
#: before start_s (twice a bare `python -c pass`) the Python interpreter itself may still be
#: starting, before flexlink's first line runs: a signal there gets Python's own handling
#: (SIGTERM ends the process at once, 143 in the shell; SIGINT may print Python's
#: KeyboardInterrupt traceback).


def _up_argv(*extra: str) -> list[str]:
    return [
        sys.executable, "-m", "flexlink_bringup.cli", "up", "--mode", "realtime",
        "--duration", "1", "--no-record", "--discovery-wait", "0.5",
        "--max-late-fraction", "1", "--max-saturation", "10", *extra,
    ]  # fmt: skip


def _alive(pids: list[int]) -> list[int]:
    out = []
    for pid in pids:
        try:
            if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                out.append(pid)
        except psutil.NoSuchProcess:
            continue
    return out


def _before_flexlink(out: str, code: int, sig: int) -> bool:
    """Whether a signal hit the interpreter's own start-up, before flexlink's first line ran.

    Then Python's own handling applies: killed by the signal before any handler exists
    (``-sig``, nothing printed), or a KeyboardInterrupt while ``site`` is imported.
    """
    if "init_import_site" in out or ("Traceback" in out and "flexlink" not in out):
        return True
    return code == -sig and "flexlink" not in out


def _one_run(tmp_path: Path, delay_s: float, sig: int) -> tuple[str, float, int, str]:
    """Start, signal after ``delay_s``; return (phase, seconds to exit, exit code, output)."""
    proc = subprocess.Popen(
        _up_argv(), cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    kids: list[int] = []
    end = time.monotonic() + delay_s
    while time.monotonic() < end and proc.poll() is None:
        try:
            kids = sorted(set(kids) | {k.pid for k in psutil.Process(proc.pid).children(True)})
        except psutil.Error:
            pass
        time.sleep(0.02)
    if proc.poll() is not None:
        out = proc.communicate()[0]
        return "ended before the signal", 0.0, proc.returncode, out
    proc.send_signal(sig)
    t0 = time.monotonic()
    try:
        out = proc.communicate(timeout=30)[0]
    except subprocess.TimeoutExpired:
        proc.kill()
        out = proc.communicate()[0]
    took = time.monotonic() - t0
    left = _alive(kids)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"children left after {signal.Signals(sig).name}: {left}\n{out}"
    return "signalled", took, proc.returncode, out


@pytest.mark.timeout(1800)  # 20 runs of flexlink up; ~2 min on a quiet machine, 10+ min loaded
def test_a_signal_at_a_random_instant_ends_flexlink_up_cleanly_within_2_s(tmp_path: Path) -> None:
    seed = int(os.environ.get("FLEXLINK_SIGNAL_SEED", "21"))
    rng = random.Random(seed)
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    start_s = max(0.2, 2 * (time.monotonic() - t0))
    t0 = time.monotonic()
    calibration = subprocess.run(
        _up_argv(), cwd=tmp_path, capture_output=True, text=True, timeout=300, check=False
    )
    run_s = time.monotonic() - t0
    assert calibration.returncode in (0, 1), calibration.stdout + calibration.stderr
    runs: list[tuple[float, str, float, int]] = []
    failures: list[str] = []
    early: list[float] = []  # instants that fell into the interpreter's own start-up
    for k in range(RUNS):
        sig = signal.SIGINT if k % 2 == 0 else signal.SIGTERM
        delay = rng.uniform(start_s, run_s)
        phase, took, code, out = _one_run(tmp_path, delay, sig)
        while phase != "signalled" or _before_flexlink(out, code, sig):
            if phase != "signalled":  # the run was faster than the instant: an earlier one
                assert code in (0, 1), out  # 1: a fault of the episode (a loaded machine)
                delay = start_s + (delay - start_s) * 0.6
            else:  # the interpreter was still starting (site, runpy): Python's, a later one
                early.append(delay)
                delay += 0.5
            phase, took, code, out = _one_run(tmp_path, delay, sig)
        runs.append((delay, signal.Signals(sig).name, took, code))
        want = 130 if sig == signal.SIGINT else 143
        problems = []
        if code != want:
            problems.append(f"exit {code}, not {want}")
        if took > 2.0:
            problems.append(f"took {took:.2f} s")
        if "Traceback" in out or "KeyboardInterrupt" in out:
            problems.append("a traceback")
        if problems:
            failures.append(
                f"run {k} ({signal.Signals(sig).name} at {delay:.2f} s): {', '.join(problems)}\n"
                + out[-3000:]
            )
    summary = ", ".join(f"{d:.2f}s {s} -> {c} in {t:.2f}s" for d, s, t, c in runs)
    print(f"start_s {start_s:.2f}, run_s {run_s:.2f}, in Python's start-up: {early}; {summary}")
    assert not failures, (
        f"seed {seed}, start_s {start_s:.2f}, run_s {run_s:.2f}: "
        + "\n".join(failures)
        + f"\nall runs: {summary}"
    )


def test_a_background_job_of_a_script_stops_on_sigint(tmp_path: Path) -> None:
    """`flexlink up --forever &` in a script inherits SIGINT ignored; kill -INT must stop it."""
    argv = [sys.executable, "-m", "flexlink_bringup.cli", "up", "--forever", "--no-record",
            "--quiet", "--discovery-wait", "0.5"]  # fmt: skip
    script = (
        f"{' '.join(shlex.quote(a) for a in argv)} & pid=$!\n"
        "sleep 8\n"
        "t0=$(date +%s%N); kill -INT $pid; wait $pid; code=$?; t1=$(date +%s%N)\n"
        'echo "code=$code took_ms=$(( (t1 - t0) / 1000000 ))"\n'
    )
    proc = subprocess.run(
        ["bash", "-c", script],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("code=")]
    assert line, proc.stdout + proc.stderr
    fields = dict(f.split("=") for f in line[0].split())
    assert fields["code"] == "130", proc.stdout + proc.stderr
    assert int(fields["took_ms"]) < 2000, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_second_signal_forces_the_exit(tmp_path: Path) -> None:
    """Two SIGTERMs in a row during start-up: out at once, 143, no child left."""
    proc = subprocess.Popen(
        _up_argv(), cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    kids: list[int] = []
    deadline = time.monotonic() + 60
    while len(kids) < 3 and time.monotonic() < deadline:
        kids = [k.pid for k in psutil.Process(proc.pid).children(True)]
        time.sleep(0.02)
    assert len(kids) >= 3
    proc.send_signal(signal.SIGTERM)
    time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    out = proc.communicate(timeout=30)[0]
    took = time.monotonic() - t0
    assert proc.returncode == 143, out
    assert took < 1.5, f"{took:.2f} s\n{out}"
    time.sleep(0.5)
    assert not _alive(kids), out
