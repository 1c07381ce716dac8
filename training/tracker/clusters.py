"""Content clusters for cluster-and-distill (paper section 4.2), derived from the references themselves.

The data's content labels do not map one to one onto the paper's four clusters (a "walk" take of
dataset-2 goes back and forth and so turns; a wave is upper-body work while standing), so each reference is
placed by its root path and its arm energy:
- upper-body: arm joints carry a large share of the joint-velocity energy, or the root barely travels;
- circle: the heading keeps turning one way over most of the clip (total turn beyond `circle_turn_deg`);
- turning: the heading changes by more than `turn_deg` overall or in any 2 s window;
- straight: the rest.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from g1_robot import JOINT_NAMES
from g1_robot.reference import G1Reference
from styleg1_common.geometry import yaw_from_xyzw

CLUSTERS = ("straight", "turning", "circle", "upper_body")
_ARM = np.array([i for i, n in enumerate(JOINT_NAMES) if any(k in n for k in ("shoulder", "elbow", "wrist"))])


@dataclass(frozen=True)
class ClusterRules:
    turn_deg: float = 45.0
    circle_turn_deg: float = 300.0
    window_s: float = 2.0
    arm_energy_share: float = 0.45
    min_travel_speed: float = 0.15   # m/s mean root speed below which a clip is "in place"


def cluster_features(ref: G1Reference, rules: ClusterRules = ClusterRules()) -> dict[str, float]:
    yaw = np.unwrap(yaw_from_xyzw(ref.root_orientation))
    total_turn = float(np.degrees(abs(yaw[-1] - yaw[0])))
    w = max(1, int(rules.window_s * ref.fps))
    window_turn = float(np.degrees(np.max(np.abs(yaw[w:] - yaw[:-w])))) if ref.num_frames > w else total_turn
    dq2 = ref.joint_velocities ** 2
    arm_share = float(dq2[:, _ARM].sum() / max(dq2.sum(), 1e-9))
    xy = ref.root_position[:, :2]
    speed = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum() / max(ref.duration, 1e-9))
    return {"total_turn_deg": total_turn, "window_turn_deg": window_turn, "arm_energy_share": arm_share,
            "mean_speed_m_s": speed}


def assign_cluster(ref: G1Reference, rules: ClusterRules = ClusterRules()) -> str:
    f = cluster_features(ref, rules)
    if f["arm_energy_share"] > rules.arm_energy_share or f["mean_speed_m_s"] < rules.min_travel_speed:
        return "upper_body"
    if f["total_turn_deg"] > rules.circle_turn_deg:
        return "circle"
    if f["total_turn_deg"] > rules.turn_deg or f["window_turn_deg"] > rules.turn_deg:
        return "turning"
    return "straight"


def cluster_table(refs: list[G1Reference], rules: ClusterRules = ClusterRules()) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {c: [] for c in CLUSTERS}
    for r in refs:
        out[assign_cluster(r, rules)].append(r.reference_id)
    return out
