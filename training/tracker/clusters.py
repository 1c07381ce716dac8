"""Content clusters for cluster-and-distill (paper section 4.2), derived from the references themselves.

The data's content labels do not map one to one onto the paper's four clusters (a "walk" take of
dataset-2 goes back and forth and so turns; a wave is upper-body work while standing), so each reference is
placed by its root path and its arm energy:
- upper-body: arm joints carry a large share of the joint-velocity energy, or the root barely travels;
- circle: the heading keeps turning one way over most of the clip (total turn beyond `circle_turn_deg`);
- turning: the heading changes by more than `turn_deg` overall or in any 2 s window;
- straight: the rest.

Cluster-and-distill over every content the library offers clusters by the data's content
labels instead (`CONTENT_CLUSTERS`): walking of every direction and turn, running / dashing, and the
gestures performed in place. The labels are what a user asks for, and the three groups differ in what the
legs do (cyclic stepping, flight phases, stance), which is what an expert specialises in. A reference
without a known label (a generated one whose name lost it) falls back to its motion: in place or
arm-dominated -> gesture, mean root speed beyond `run_speed` -> run, else walk.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from g1_robot import JOINT_NAMES
from g1_robot.reference import G1Reference
from styleg1_common.geometry import yaw_from_xyzw

CLUSTERS = ("straight", "turning", "circle", "upper_body")
CONTENT_CLUSTERS: dict[str, tuple[str, ...]] = {
    "walk": ("walk", "walk-turn-left", "walk-turn-right", "walk-back", "walk-left", "walk-right"),
    "run": ("run", "dash"),
    "gesture": ("bow", "bye", "byebye", "call", "guide", "punch", "raise-up-both-hands", "respond", "slash",
                "wave-both-hands"),
}
CONTENT_TO_CLUSTER = {c: k for k, cs in CONTENT_CLUSTERS.items() for c in cs}
_LABEL = re.compile(r"dataset-\d_([a-z-]+?)_")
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


def _in_place(f: dict[str, float], rules: ClusterRules) -> bool:
    """Arm-dominated or barely travelling: the upper-body / gesture rule of both schemes."""
    return f["arm_energy_share"] > rules.arm_energy_share or f["mean_speed_m_s"] < rules.min_travel_speed


def assign_cluster(ref: G1Reference, rules: ClusterRules = ClusterRules()) -> str:
    f = cluster_features(ref, rules)
    if _in_place(f, rules):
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


def content_label(reference_id: str) -> str:
    """The data's content label inside a reference id (``ref-dataset-2_walk-back_proud_003``, generated
    ``gen-dataset-2_run_active_001-...``), or "" when it has none."""
    m = _LABEL.search(reference_id)
    return m.group(1) if m else ""


def content_cluster(ref: G1Reference, rules: ClusterRules = ClusterRules(), run_speed: float = 1.6) -> str:
    """``walk`` / ``run`` / ``gesture`` by the content label, else by the motion (module docstring)."""
    c = CONTENT_TO_CLUSTER.get(content_label(ref.reference_id))
    if c is not None:
        return c
    f = cluster_features(ref, rules)
    if _in_place(f, rules):
        return "gesture"
    return "run" if f["mean_speed_m_s"] > run_speed else "walk"


GENERATED = ":generated"  # the suffix of an expert for a content cluster's generated references


def is_generated(ref: G1Reference) -> bool:
    """A generated (stylized) reference: `training.tracker.stylized_refs` names them ``gen-<content clip>-...``."""
    return ref.reference_id.startswith("gen-")


def cluster_for_experts(ref: G1Reference, experts) -> str:
    """The cluster of ``ref`` in the scheme the expert set was trained on: content clusters when every expert
    is named after one, else the motion clusters of the walking-only experts (straight / turning / ...). With
    content clusters, an expert named ``<cluster>:generated`` (`GENERATED`) takes that cluster's generated
    references, the ``<cluster>`` one the recorded ones."""
    names = set(experts)
    if names and {n.removesuffix(GENERATED) for n in names} <= set(CONTENT_CLUSTERS):
        c = content_cluster(ref)
        return c + GENERATED if is_generated(ref) and c + GENERATED in names else c
    return assign_cluster(ref)
