"""How far, and which way, the robot's pelvis went against where the reference's went (horizontal plane).

Joint tracking error alone does not show a robot that steps in place or veers off, so every evaluation of the
tracker reports these beside success:

- ``displacement_ratio``: the executed pelvis displacement (start to end, m) over the reference's (1 = the robot went
  as far as the motion; a walk's style is largely its speed and reach);
- ``heading_error_deg``: the signed angle from the reference's displacement to the executed one;
- ``end_point_error_m``: the distance between where the robot ended and where the reference ended, relative to the
  common start; ``end_point_error_per_m`` divides it by the reference's displacement.
"""
from __future__ import annotations

import numpy as np

# a reference whose pelvis moves less than this (m) does not travel: its path figures are not defined
TRAVELLING_M = 0.5


def path_following(ref_root: np.ndarray, exec_root: np.ndarray) -> dict:
    """Path figures from the reference's and the executed pelvis positions ((T, >=2) each, first and last used)."""
    want = np.asarray(ref_root)[-1, :2] - np.asarray(ref_root)[0, :2]
    done = np.asarray(exec_root)[-1, :2] - np.asarray(exec_root)[0, :2]
    nw = float(np.linalg.norm(want))
    end = float(np.linalg.norm(done - want))
    return {"reference_displacement_m": nw, "executed_displacement_m": float(np.linalg.norm(done)),
            "displacement_ratio": float(np.linalg.norm(done) / nw) if nw > 1e-6 else float("nan"),
            "end_point_error_m": end,
            "end_point_error_per_m": end / nw if nw > 1e-6 else float("nan"),
            "heading_error_deg": float(np.degrees(np.arctan2(want[0] * done[1] - want[1] * done[0],
                                                              want @ done))) if nw > 1e-6 else float("nan")}


def summarise(paths: list[dict], min_displacement_m: float = TRAVELLING_M) -> dict:
    """Medians over the travelling rollouts' path figures: displacement ratio, the share within +-10 %, |heading
    error| and end-point error per metre (NaN when none travels)."""
    ps = [p for p in paths if p and p.get("reference_displacement_m", 0.0) >= min_displacement_m]
    if not ps:
        return {"travelling": 0, "displacement_ratio_median": float("nan"), "within_10pct": float("nan"),
                "heading_error_deg_median": float("nan"), "end_point_error_per_m_median": float("nan")}
    ratio = np.array([p["displacement_ratio"] for p in ps])
    return {"travelling": len(ps), "displacement_ratio_median": float(np.median(ratio)),
            "within_10pct": float(np.mean(np.abs(ratio - 1.0) <= 0.1)),
            "heading_error_deg_median": float(np.median([abs(p["heading_error_deg"]) for p in ps])),
            "end_point_error_per_m_median": float(np.median([p["end_point_error_per_m"] for p in ps]))}
