"""Process placement for the realtime control path: priorities and CPU affinity where the OS allows them.

Nothing here is required: on a machine that refuses (no CAP_SYS_NICE, a container without realtime
budget, macOS) each call logs what it could not do and the node runs as before. What each lever buys on
2 shared cores is measured in ``benchmarks/bench_realtime.py``.

* ``sys.setswitchinterval``: CPython hands the GIL to a waiting thread only every 5 ms by default, so the
  bridge's physics thread could wait that long behind its own executor thread; 0.5 ms bounds that wait.
* ``SCHED_FIFO`` for the calling thread (Linux, needs privileges): the OS runs it before any normal
  process, e.g. a training job on the same core.
* ``nice``: the fallback when FIFO is refused (a negative nice needs privileges too).
* CPU affinity: optional pinning of the whole process to given cores.
"""
from __future__ import annotations

import os
import sys

GIL_SWITCH_INTERVAL_S = 0.0005


def parse_priority(text: str) -> int | None:
    """``--rt-priority`` values: "off" / "0" -> None, "auto" -> 20, an integer 1-99 -> itself."""
    t = str(text).strip().lower()
    if t in ("off", "none", "0", ""):
        return None
    if t == "auto":
        return 20
    v = int(t)
    if not 1 <= v <= 99:
        raise ValueError(f"realtime priority {v} outside 1..99")
    return v


def prepare_process(cpus: list[int] | None = None) -> list[str]:
    """Shorten the GIL switch interval and (optionally) pin the process; returns what was done."""
    notes = []
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    notes.append(f"GIL switch interval {GIL_SWITCH_INTERVAL_S * 1e3:.1f} ms")
    if cpus:
        try:
            os.sched_setaffinity(0, set(cpus))
            notes.append(f"pinned to CPUs {sorted(cpus)}")
        except (AttributeError, OSError, ValueError) as e:
            notes.append(f"CPU affinity {cpus} refused ({e})")
    return notes


def raise_thread_priority(priority: int | None, nice_fallback: int = -5) -> str:
    """Give the calling thread SCHED_FIFO ``priority``, else a lower nice value; say which happened."""
    if priority is None:
        return "priority unchanged (off)"
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            return f"SCHED_FIFO priority {priority}"
        except (OSError, PermissionError) as e:
            fifo_err = str(e)
    else:
        fifo_err = "not supported on this OS"
    try:
        # on Linux setpriority(PRIO_PROCESS, 0) changes the calling thread only
        os.setpriority(os.PRIO_PROCESS, 0, nice_fallback)
        return f"SCHED_FIFO refused ({fifo_err}); nice {nice_fallback}"
    except (AttributeError, OSError, PermissionError) as e:
        return f"SCHED_FIFO refused ({fifo_err}); nice refused ({e}); normal priority"


def lower_nice(value: int = -5) -> str:
    """Nice value for the calling thread and the threads it creates afterwards (Linux: per thread)."""
    if value == 0:
        return "nice unchanged"
    try:
        os.setpriority(os.PRIO_PROCESS, 0, value)
        return f"nice {value}"
    except (AttributeError, OSError, PermissionError) as e:
        return f"nice {value} refused ({e})"
