"""ROS domain claiming for test runs: an exclusive lock on a file per domain, held for the whole session, so
two runs on one machine never share a domain (a node left over in a shared domain answers the other's
requests). Used by tests/conftest.py and tested in tests/test_robot_table.py."""
from __future__ import annotations

import fcntl
import os
import random
import tempfile
from pathlib import Path


def claim_free_domain(start: int | None = None) -> tuple[int, object]:
    """(domain, open lock file); keep the file object alive as long as the domain is in use."""
    start = random.Random(os.getpid()).randint(0, 89) if start is None else start
    for k in range(90):
        dom = 10 + (start + k) % 90
        f = open(Path(tempfile.gettempdir()) / f"styleg1-ros-domain-{dom}.lock", "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        return dom, f
    raise RuntimeError("every ROS domain 10..99 is held by another StyleG1 test run")
