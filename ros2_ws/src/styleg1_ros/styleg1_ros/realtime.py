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
* ``gc.freeze()`` once the node is built: a full garbage collection walks every tracked object, and a node
  that imported torch, MuJoCo and rclpy holds ~170 000 of them (measured: 40 ms per full collection on an
  idle core, more when preempted); frozen, the start-up heap is never walked again and the collections of
  the control loop's short-lived messages stay sub-millisecond.
"""
from __future__ import annotations

import os
import sys
import threading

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


def process_threads() -> list[int]:
    """Thread ids of this process (Linux: /proc/self/task; elsewhere just the calling thread, 0).

    Affinity and nice are per thread on Linux, and the node is built (DDS threads started) before its
    options are known, so placement is applied to every thread that exists; threads created later inherit
    it from the thread that creates them."""
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except (FileNotFoundError, NotADirectoryError, PermissionError, ValueError):
        return [0]


def prepare_process(cpus: list[int] | None = None) -> list[str]:
    """Shorten the GIL switch interval and (optionally) pin the process; returns what was done."""
    notes = []
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    notes.append(f"GIL switch interval {GIL_SWITCH_INTERVAL_S * 1e3:.1f} ms")
    if cpus:
        try:
            for tid in process_threads():
                os.sched_setaffinity(tid, set(cpus))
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
    """Nice value for every thread of the process and the threads created afterwards (Linux: per thread)."""
    if value == 0:
        return "nice unchanged"
    try:
        for tid in process_threads():
            os.setpriority(os.PRIO_PROCESS, tid, value)
        return f"nice {value}"
    except (AttributeError, OSError, PermissionError) as e:
        return f"nice {value} refused ({e})"


def robot_side_placement(cpus: list[int] | None, rt_priority: int | None) -> tuple[list[str], object]:
    """The realtime placement of a robot-side process (a simulated robot or a bridge), called once it is built and
    before its timing thread starts: the GIL switch interval and pinning (``prepare_process``), nice -5 for every
    thread so far, SCHED_FIFO two steps below its timing thread's ``rt_priority`` for DDS's own threads (they carry
    the state and the commands), the start-up heap frozen; and the ``Spin.thread_setup`` of its data-path executor:
    SCHED_FIFO one step below ``rt_priority`` (None: no FIFO anywhere), so that a busy process sharing the core does
    not sit between a message's arrival and its handling. Measured with the simulated bridge and the tracker beside
    a busy process, state -> command p99 while tracking: ~12 ms with all of them at normal priority, ~7 ms with the
    executors at FIFO, ~3 ms with DDS's threads at FIFO too."""
    notes = prepare_process(cpus)
    notes.append(f"threads: {lower_nice(-5)}")
    if rt_priority is not None:
        notes.append(f"DDS threads: {threads_fifo(max(1, rt_priority - 2))}")
    notes.append(freeze_heap())
    setup = None if rt_priority is None else (lambda: raise_thread_priority(max(1, rt_priority - 1)))
    return notes, setup


def threads_fifo(priority: int) -> str:
    """SCHED_FIFO ``priority`` for every thread that exists now (DDS's own), the calling thread's policy kept."""
    me = threading.get_native_id()
    done = 0
    try:
        for tid in process_threads():
            if tid != me:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
                done += 1
        return f"SCHED_FIFO {priority} for {done} threads"
    except (AttributeError, OSError, PermissionError) as e:
        return f"SCHED_FIFO {priority} for the DDS threads refused ({e})"


def freeze_heap() -> str:
    """Move everything allocated so far out of the collector's reach (call once the node is built)."""
    import gc

    gc.collect()
    n = len(gc.get_objects())
    gc.freeze()
    return f"gc.freeze() of {n} start-up objects"


class GcPauses:
    """Durations of the garbage collector's runs in this process (``gc.callbacks``), for the latency report."""

    def __init__(self) -> None:
        import gc
        import time

        self._clock = time.perf_counter
        self._t0: float | None = None
        self.pauses: list[tuple[int, float]] = []  # (generation, seconds)
        gc.callbacks.append(self._cb)

    def _cb(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t0 = self._clock()
        elif self._t0 is not None:
            self.pauses.append((int(info.get("generation", -1)), self._clock() - self._t0))
            self._t0 = None

    def summary(self) -> dict:
        if not self.pauses:
            return {"collections": 0}
        d = [p for _, p in self.pauses]
        return {"collections": len(d), "max_ms": 1e3 * max(d), "total_ms": 1e3 * sum(d),
                "full_collections": sum(1 for g, _ in self.pauses if g == 2)}


def exit_if_shutdown_hangs(seconds: float = 5.0, code: int = 3) -> None:
    """Once a node has been asked to stop: end the process after ``seconds`` even if its shutdown hangs
    (an executor waiting on a callback blocked in a service call). The graph escalates SIGINT -> SIGTERM
    -> SIGKILL, but a node whose parent died (PR_SET_PDEATHSIG sent SIGTERM) has nobody to escalate:
    measured, a tracker_node stopped mid-reset stayed up minutes later and answered the next graph's goals."""
    import threading

    def _bail() -> None:
        print(f"shutdown did not finish within {seconds:.0f} s: exiting", file=sys.stderr, flush=True)
        os._exit(code)

    t = threading.Timer(seconds, _bail)
    t.daemon = True
    t.start()


def percentiles_ms(values_s) -> dict:
    """p50 / p99 / max in milliseconds of a list of durations in seconds ({} when empty)."""
    if len(values_s) == 0:
        return {}
    import numpy as np

    e = np.asarray(values_s, dtype=np.float64) * 1e3
    return {"n": int(e.size), "p50_ms": float(np.percentile(e, 50)), "p99_ms": float(np.percentile(e, 99)),
            "max_ms": float(e.max())}


RT_PRIORITY_HELP = ("realtime: SCHED_FIFO priority of the {thread} thread (1-99, 'auto' = 20, 'off'); falls back to "
                    "nice -5, then to normal priority where the OS refuses")


def write_stats(path, stats: dict) -> None:
    """A node's exit figures (``stats_out`` parameter) as JSON; nothing when no path was given."""
    if not path:
        return
    import json
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(stats, indent=2))
