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
