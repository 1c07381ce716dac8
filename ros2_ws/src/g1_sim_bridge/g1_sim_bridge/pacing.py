"""The wall clock a realtime simulated robot keeps: one simulator step tied to one wall time (the anchor), the step
due at a wall time, the wall time of a step, and a re-anchor after a stall instead of a sprint to catch up. One home
for the pacing of both simulated robots (the direct bridge, ``node.py``, and the G1 behind lowcmd / lowstate,
``unitree_sim.py``); each keeps its own loop (what it publishes, and when)."""
from __future__ import annotations


class WallClockAnchor:
    STALL_S = 0.5  # a machine stalled longer than this is re-anchored, not caught up (the robot would sprint)

    def __init__(self, dt: float) -> None:
        self.dt = float(dt)
        self.t0: float | None = None  # wall time (perf_counter) of ``step0``; None until the first anchor
        self.step0 = 0

    def anchor(self, now: float, step: int) -> None:
        """Tie simulator step ``step`` to wall time ``now`` (start, reset, after a stall)."""
        self.t0, self.step0 = float(now), int(step)

    @property
    def anchored(self) -> bool:
        return self.t0 is not None

    def due(self, now: float) -> int:
        """The last step whose wall time is at or before ``now``."""
        return self.step0 + int((now - self.t0) / self.dt + 1e-9)

    def wall_of(self, step: int) -> float:
        return self.t0 + (step - self.step0) * self.dt

    def next_multiple(self, step: int, every: int) -> int:
        """The first multiple of ``every`` after ``step`` (the next publication's step)."""
        return (step // every + 1) * every

    def stalled(self, now: float, step: int) -> float:
        """Seconds the simulator at ``step`` is behind the wall clock if more than ``STALL_S``, else 0."""
        behind = (self.due(now) - step) * self.dt
        return behind if behind > self.STALL_S else 0.0


class PhysicsThread:
    """The realtime physics thread of a simulated robot (none in lockstep): started with the node's spin, stopped
    on its shutdown, and the process's CPU share over the wall time since ``restart_clock``."""

    def __init__(self, loop, realtime: bool) -> None:
        import threading
        import time

        self._time = time
        self.stop_event = threading.Event()
        self.thread = threading.Thread(target=loop, name="physics", daemon=True) if realtime else None
        self.restart_clock()

    def restart_clock(self) -> None:
        self.t_wall, self.t_cpu = self._time.monotonic(), self._time.process_time()

    def start(self) -> None:
        if self.thread is not None:
            self.thread.start()

    def stop(self) -> tuple[float, float]:
        """Stop the thread -> (wall s since the clock started, CPU share of the process over it)."""
        self.stop_event.set()
        if self.thread is not None and self.thread.is_alive():
            self.thread.join(timeout=2.0)
        wall = self._time.monotonic() - self.t_wall
        return wall, (self._time.process_time() - self.t_cpu) / max(wall, 1e-9)
