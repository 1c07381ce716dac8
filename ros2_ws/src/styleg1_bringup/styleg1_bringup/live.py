"""Timing of a live style change (no rclpy): where on the running reference the new motion can take over.

The tracker has committed to its reference up to its current frame plus the 1 s preview. A change needs wall
time (regenerate, retarget, splice, swap: ~0.5 s here), during which the robot's clock moves on -- at the wall
clock's pace on a robot, several times faster in a lockstep simulation. So the splice is planned at

    now (the last status frame, aged by the robot clock's rate) + preview + one control period + lead,

with the lead = rate x (the recent changes' duration x a safety factor), or the caller's own. The tracker
refuses a splice that arrives too late (it checks against what it has really committed), and the director then tries
once more with twice the lead.
"""
from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass

from g1_robot import CONTROL_PERIOD_S
from tracker_node.reference import PREVIEW_HORIZON_S


class ClockRate:
    """Robot-clock seconds per wall second, from (wall arrival, stamp) pairs of the tracker's status stream."""

    def __init__(self, window_s: float = 1.0) -> None:
        self.window_s = window_s
        self.samples: deque[tuple[float, float]] = deque(maxlen=4096)
        self.lock = threading.Lock()

    def add(self, wall: float, stamp: float) -> None:
        with self.lock:
            if self.samples and stamp < self.samples[-1][1]:
                self.samples.clear()  # the robot's clock restarted (a reset)
            self.samples.append((wall, stamp))
            while len(self.samples) > 2 and wall - self.samples[0][0] > self.window_s:
                self.samples.popleft()

    def rate(self, default: float = 1.0) -> float:
        with self.lock:
            if len(self.samples) < 2:
                return default
            (w0, s0), (w1, s1) = self.samples[0], self.samples[-1]
        if w1 - w0 < 0.05:
            return default
        return max((s1 - s0) / (w1 - w0), 0.0)


@dataclass(frozen=True)
class SplicePlan:
    splice_frame: int     # reference frame (ref_fps) from which the new reference takes over
    from_frame: int       # generator frame (gen_fps) from which the motion is regenerated
    lead_s: float         # robot-clock seconds planned between the committed preview and the splice


def plan_splice(status_frame: int, status_age_s: float, ref_fps: float, gen_fps: float, rate: float,
                expected_change_s: float, lead_s: float = 0.0, safety: float = 1.5) -> SplicePlan:
    """The splice for a change started ``status_age_s`` wall seconds after the tracker reported ``status_frame``."""
    for name, v in (("status_age_s", status_age_s), ("rate", rate), ("expected_change_s", expected_change_s),
                    ("lead_s", lead_s)):
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"{name} must be finite and >= 0, got {v}")
    lead = lead_s if lead_s > 0.0 else rate * expected_change_s * safety + 0.1
    now = status_frame / ref_fps + rate * status_age_s
    t = now + PREVIEW_HORIZON_S + CONTROL_PERIOD_S + lead
    splice = int(math.ceil(t * ref_fps)) + 1
    # the generator keeps the latent of the frames before the splice's time (one frame of margin)
    from_frame = max(1, int(math.floor(splice / ref_fps * gen_fps)) - 1)
    return SplicePlan(splice, from_frame, lead)
