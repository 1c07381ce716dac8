"""Wall-clock figures of the tracker's control path (written per trial into the node's --stats-out JSON)."""
from __future__ import annotations

import numpy as np


class LatencyStats:
    """Wall-clock figures of the control path, as the tracker sees it (realtime mode is where they matter).

    * ``compute``: state callback entered -> joint targets published (observation, policy, safety rules);
    * ``state_gap``: wall time between two consecutive robot states (20 ms when the stream is healthy; a
      hole in the stream shows up here as a gap of several periods);
    * ``state_age``: how late each state arrived against the bridge's clock, i.e. its wall arrival time
      minus its stamp, less the smallest such offset of the trial (the clock offset). The floor is the
      fastest delivery seen, so this is the delay added on top of it.
    """

    def __init__(self) -> None:
        self.compute: list[float] = []
        self.gap: list[float] = []
        self.offsets: list[float] = []
        self._last: float | None = None

    def state(self, wall: float, stamp: float) -> None:
        if self._last is not None:
            self.gap.append(wall - self._last)
        self._last = wall
        self.offsets.append(wall - stamp)

    def summary(self) -> dict:
        def pct(v) -> dict:
            if not len(v):
                return {}
            a = np.asarray(v) * 1e3
            return {"n": int(a.size), "p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
                    "max_ms": float(a.max())}
        off = np.asarray(self.offsets)
        return {"compute": pct(self.compute), "state_gap": pct(self.gap),
                "state_age": pct(off - off.min()) if off.size else {}}


def stale_after_s(mode: str, control_period: float, stale_periods: int, gaps) -> float:
    """Wall time without a robot state after which the tracker counts the state as stale (and holds the robot).

    Realtime: ``stale_periods`` control periods, the robot's own clock. Lockstep: the bridge's clock waits for each
    answer, so the robot cannot fall while a state is late, and the bridge's own pace, not the control period, is
    what a state is late against. A bridge paced slower than real time (``lockstep_speed:=0.33``: a state every
    ~60 ms of wall time) would otherwise be "stale" between any two of its states (measured: 30 holds in one 9 s
    walk at 61-65 ms, each a hold status on which the trial director refused a change). Lockstep uses the median of
    ``gaps`` (recent wall times between consecutive states) when it is longer than the control period; until 5 gaps
    are known, the longest one seen or 5 control periods, whichever is longer."""
    unit = control_period
    if mode == "lockstep":
        gaps = list(gaps)
        unit = max(unit, float(np.median(gaps))) if len(gaps) >= 5 else max(5 * unit, max(gaps, default=0.0))
    return stale_periods * unit
