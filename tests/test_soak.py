"""The short soak (CI): consecutive trials on one graph with random SIGKILLs and malformed requests; the long one
is `make soak` (120 trials)."""
from __future__ import annotations

import os
import time

import pytest

from styleg1_bringup.soak import run_soak
from styleg1_ros.shm import clean_stale_segments, orphan_segments, stale_segments

pytestmark = pytest.mark.ros


def test_short_soak(tmp_path):
    r = run_soak(tmp_path / "soak", trials=10, kill_every=3, malformed_every=5, seed=3, time_limit_s=900)
    print(f"\nsoak: {r.trials} trials, {r.faults} faults ({'; '.join(r.fault_log)}), clean {r.clean_succeeded}/"
          f"{r.clean_trials} succeeded, faulted that still succeeded {r.faulted_succeeded}, malformed "
          f"{r.malformed_refused}/{r.malformed_requests} refused, bags {r.bags_readable}/{r.bags}, shm segments "
          f"removed {r.shm_segments_removed}, trial wall first {r.wall_first10_s:.2f} s / last {r.wall_last10_s:.2f} s, "
          f"{r.total_s:.0f} s in all")
    assert r.trials == 10 and r.faults >= 2, r.fault_log
    assert r.clean_succeeded == r.clean_trials, r.failures
    assert r.malformed_refused == r.malformed_requests
    assert r.bags_readable == r.bags
    assert r.processes_left == []


def test_stale_shared_memory_segments_are_found_and_removed(tmp_path):

    import subprocess
    import sys

    root = tmp_path
    for name in ("fastrtps_aaaa", "fastrtps_bbbb", "fastrtps_port7001"):
        (root / name).write_bytes(b"x" * 100)
        (root / f"{name}_el").write_bytes(b"")
    (root / "sem.fastrtps_port7001_mutex").write_bytes(b"")
    (root / "fastrtps_orphan").write_bytes(b"x" * 10)  # no lock file at all
    old = time.time() - 120
    for f in root.iterdir():
        os.utime(f, (old, old))
    # a live owner holds its lock (in another process, as Fast DDS does)
    holder = subprocess.Popen([sys.executable, "-c", "import fcntl, os, sys, time; fd = os.open(sys.argv[1], os.O_RDWR); "
                               "fcntl.flock(fd, fcntl.LOCK_EX); print('held', flush=True); time.sleep(60)",
                               str(root / "fastrtps_aaaa_el")], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert sorted(p.name for p in stale_segments(root)) == ["fastrtps_bbbb_el", "fastrtps_port7001_el"]
        assert [p.name for p in orphan_segments(root)] == ["fastrtps_orphan"]
        n, freed = clean_stale_segments(root)  # by default never a segment without a lock file
        assert n == 2 and freed == 200
        assert sorted(p.name for p in root.iterdir()) == ["fastrtps_aaaa", "fastrtps_aaaa_el", "fastrtps_orphan"]
        assert clean_stale_segments(root, orphans=True) == (1, 10)
        assert sorted(p.name for p in root.iterdir()) == ["fastrtps_aaaa", "fastrtps_aaaa_el"]
    finally:
        holder.kill()

