"""Issue 21, reproduction 6: a disk that fills during a recording.

On a 2 MB tmpfs (mounted for the test; skipped when this process may not mount, e.g. not root),
as in the issue: ``min_free_bytes: 0``, a lockstep ``flexlink up`` recording into it. Before, the
recorder logged "No space left on device", then died with an OSError traceback in
``writer.close`` and left an unfinalized bag. Now it stops recording, frees its reserve
(``reserve_bytes``), finalizes the bag, says how many ticks it kept and exits 1 without a
traceback; ``flexlink up`` names the stopped recorder as a fault of the episode; ``bag info``
reads the bag. Without a reserve the bag may stay unfinalized: ``bag info`` then names ``bag
recover``, which writes the repaired bag next to it once there is space again.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from flexlink_record.errors import BagReadError, BagWriteError
from flexlink_record.info import bag_info
from flexlink_record.recover import recover_bag
from flexlink_record.writer import BagWriter, WriterOptions
from record_support import executable

GA_GAINS = Path(__file__).resolve().parents[2] / "config" / "gains" / "thesis_ga.yaml"


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 2 MB tmpfs (``mount -t tmpfs -o size=2m``), unmounted afterwards."""
    mount = tmp_path / f"disk-{uuid.uuid4().hex[:8]}"
    mount.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mount)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def _fill(bag: BagWriter) -> int:
    """Write 1 kB messages until the disk is full; return how many went in."""
    cid = bag.add_topic("/flexlink/blob", "std_msgs/msg/String")
    payload = os.urandom(1000)  # (the same in every message: zstd compresses across them)
    n = 0
    with pytest.raises(BagWriteError, match="No space left on device"):
        for n in range(100_000):
            bag.write(cid, 1_000_000_000 + n * 1_000_000, b"\x00\x01\x00\x00" + payload)
    return n


def test_a_writer_on_a_full_disk_finalizes_with_its_reserve(small_disk: Path) -> None:
    path = small_disk / "bag"
    bag = BagWriter(path, WriterOptions(min_free_bytes=0, reserve_bytes=256 << 10,
                                        chunk_size_bytes=64 << 10))  # fmt: skip
    written = _fill(bag)
    assert bag.write_error is not None and not bag.reserve_path.exists()
    bag.close()  # no exception: the freed reserve holds the rest and the summary
    info = bag_info(path)
    # the message whose chunk could not be written first is in it too (it was in the chunk)
    assert 0 < info.message_count <= written + 1
    assert (path / "metadata.yaml").exists() and not (path / ".reserve").exists()


def test_without_a_reserve_the_bag_is_recoverable_once_there_is_space(
    small_disk: Path, tmp_path: Path
) -> None:
    path = small_disk / "bag"
    bag = BagWriter(path, WriterOptions(min_free_bytes=0, chunk_size_bytes=64 << 10))
    _fill(bag)
    try:
        bag.close()
        finalized = True
    except BagWriteError as exc:  # the summary did not fit: named, not a bare OSError
        assert "No space left on device" in str(exc)
        finalized = False
    if not finalized:
        with pytest.raises(BagReadError, match="flexlink bag recover"):
            bag_info(path)
        with pytest.raises(BagWriteError):  # still full: recover refuses to write there
            recover_bag(path)
        # space returns (here: the file is copied to a disk with space) and recover writes
        # the repaired bag next to it
        moved = tmp_path / "moved" / "bag"
        shutil.copytree(path, moved)
        result = recover_bag(moved)
        assert result.output == moved.with_name("bag_recovered") and result.message_count > 0
        assert bag_info(result.output).message_count == result.message_count


@pytest.mark.graph
def test_flexlink_up_recording_onto_a_full_disk(small_disk: Path, tmp_path: Path) -> None:
    """The issue's case: lockstep, recording onto a 2 MB tmpfs until it is full."""
    gains = tmp_path / "gains.yaml"  # the thesis' GA gains, and the recorder's min_free_bytes
    gains.write_text(
        GA_GAINS.read_text() + "/flexlink/recorder:\n  ros__parameters:\n    min_free_bytes: 0\n"
    )
    proc = subprocess.run(
        [sys.executable, executable("flexlink_bringup", "flexlink"), "up", "--mode", "lockstep",
         "--duration", "30", "--gains", str(gains), "--runs-dir", str(small_disk),
         "--discovery-wait", "0.5"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    err = proc.stderr
    assert "Traceback" not in err, err
    assert "recording stopped:" in err and "No space left on device" in err, err
    assert "finalized after the recording stopped: it keeps" in err, err
    assert proc.returncode == 1, proc.stdout + err
    assert "episode: FAILED (" in proc.stdout and "the recorder stopped" in proc.stdout
    bags = list(small_disk.glob("*/bag"))
    assert len(bags) == 1
    info = bag_info(bags[0])
    line = next(ln for ln in err.splitlines() if "finalized after the recording stopped" in ln)
    kept = int(line.split(" encoder ticks")[0].rsplit(",", 1)[1])
    messages = int(line.split("it keeps ")[1].split()[0])
    assert messages == info.message_count and kept == sum(e.received for e in info.episodes) > 0
    assert info.partial, json.dumps(info.as_dict()["episodes"])  # labelled: shorter than 30 s
