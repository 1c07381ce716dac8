"""Fast DDS shared-memory segments that killed processes left in /dev/shm, found and removed.

Every Fast DDS participant maps a segment ``/dev/shm/fastrtps_<id>`` (and each port one ``fastrtps_port<n>``) and
holds an ``flock`` on its ``_el`` file while it lives. A SIGKILLed process cannot unmap or unlink them: a graph whose
nodes are killed and restarted many times fills /dev/shm (65 stale segments, 39 MB, after a day of tests here), and
Fast DDS keeps trying the dead ports. A segment whose ``_el`` lock nobody holds is stale; this removes it with its
lock file and its port mutex (what ``fastdds shm clean`` does, which the PyPI ROS 2 does not ship).

    python -m styleg1_ros.shm            # remove the stale segments, say how many
    python -m styleg1_ros.shm --orphans  # also segments without any lock file (only with no ROS process running)
"""
from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path

SHM = Path("/dev/shm")
MIN_AGE_S = 5.0  # a segment younger than this may be one whose owner is still taking its lock


def stale_segments(root: Path = SHM, min_age_s: float = MIN_AGE_S) -> list[Path]:
    """The ``_el`` lock files of Fast DDS segments whose owner is gone."""
    out = []
    if not root.is_dir():
        return out
    now = time.time()
    for el in root.glob("fastrtps_*_el"):
        try:
            if now - el.stat().st_mtime < min_age_s:
                continue
            fd = os.open(el, os.O_RDWR)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue  # held: a live participant
        else:
            fcntl.flock(fd, fcntl.LOCK_UN)
            out.append(el)
        finally:
            os.close(fd)
    return out


def orphan_segments(root: Path = SHM, min_age_s: float = 60.0) -> list[Path]:
    """Segments without any lock file (their ``_el`` already gone), older than ``min_age_s``."""
    if not root.is_dir():
        return []
    now = time.time()
    out = []
    for f in root.glob("fastrtps_*"):
        if f.name.endswith("_el") or (root / f"{f.name}_el").exists():
            continue
        try:
            if now - f.stat().st_mtime >= min_age_s:
                out.append(f)
        except FileNotFoundError:
            pass
    return out


def clean_stale_segments(root: Path = SHM, min_age_s: float = MIN_AGE_S, orphans: bool = False) -> tuple[int, int]:
    """Remove every stale segment (its data, lock file and port mutex); (segments removed, bytes freed).

    ``orphans`` also removes segments that have no lock file at all -- only safe when no Fast DDS process runs:
    a live participant's port segment can lack one, and unlinking it cuts that participant off (measured: a soak
    whose clean-up removed such segments lost every /g1/reset answer to the long-lived client for 60 s)."""
    n = freed = 0
    extra = [Path(f"{o}_el") for o in orphan_segments(root)] if orphans else []
    for el in [*stale_segments(root, min_age_s), *extra]:
        base = el.name[:-len("_el")]
        for f in (root / base, el, root / f"sem.{base}_mutex"):
            try:
                freed += f.stat().st_size
                f.unlink()
            except FileNotFoundError:
                pass
        n += 1
    return n, freed


if __name__ == "__main__":
    import sys

    count, size = clean_stale_segments(orphans="--orphans" in sys.argv[1:])
    print(f"removed {count} stale Fast DDS shared-memory segments ({size / 1e6:.1f} MB)")
