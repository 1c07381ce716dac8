"""Writes BVH files of one humanoid under the joint names of the common skeletons (Mixamo, CMU, LAFAN1,
100STYLE, or a custom naming), in any unit and up axis: the tests' own files, no downloads."""
from __future__ import annotations

import numpy as np

# a humanoid in metres, y up, facing +z (left = +x): role -> (parent role, offset)
BODY = {
    "hips": (None, (0.0, 0.95, 0.0)),
    "hipL": ("hips", (0.09, -0.05, 0.0)), "kneeL": ("hipL", (0.0, -0.42, 0.0)),
    "ankleL": ("kneeL", (0.0, -0.42, 0.0)), "toeL": ("ankleL", (0.0, -0.05, 0.12)),
    "hipR": ("hips", (-0.09, -0.05, 0.0)), "kneeR": ("hipR", (0.0, -0.42, 0.0)),
    "ankleR": ("kneeR", (0.0, -0.42, 0.0)), "toeR": ("ankleR", (0.0, -0.05, 0.12)),
    "spine1": ("hips", (0.0, 0.10, 0.0)), "spine2": ("spine1", (0.0, 0.12, 0.0)), "spine3": ("spine2", (0.0, 0.12, 0.0)),
    "neck": ("spine3", (0.0, 0.15, 0.0)), "head": ("neck", (0.0, 0.10, 0.0)),
    "collarL": ("spine3", (0.03, 0.10, 0.0)), "shoulderL": ("collarL", (0.15, 0.0, 0.0)),
    "elbowL": ("shoulderL", (0.28, 0.0, 0.0)), "wristL": ("elbowL", (0.25, 0.0, 0.0)),
    "collarR": ("spine3", (-0.03, 0.10, 0.0)), "shoulderR": ("collarR", (-0.15, 0.0, 0.0)),
    "elbowR": ("shoulderR", (-0.28, 0.0, 0.0)), "wristR": ("elbowR", (-0.25, 0.0, 0.0)),
}


def _names(skeleton: str) -> dict[str, str]:
    side = lambda pat: {f"{r}{c}": pat[r].format(s=s) for r in pat for c, s in (("L", "Left"), ("R", "Right"))}  # noqa: E731
    if skeleton == "mixamo":
        p = "mixamorig:"
        return {"hips": p + "Hips", "spine1": p + "Spine", "spine2": p + "Spine1", "spine3": p + "Spine2",
                "neck": p + "Neck", "head": p + "Head",
                **side({"hip": p + "{s}UpLeg", "knee": p + "{s}Leg", "ankle": p + "{s}Foot", "toe": p + "{s}ToeBase",
                        "collar": p + "{s}Shoulder", "shoulder": p + "{s}Arm", "elbow": p + "{s}ForeArm",
                        "wrist": p + "{s}Hand"})}
    if skeleton == "lafan1":
        return {"hips": "Hips", "spine1": "Spine", "spine2": "Spine1", "spine3": "Spine2", "neck": "Neck", "head": "Head",
                **side({"hip": "{s}UpLeg", "knee": "{s}Leg", "ankle": "{s}Foot", "toe": "{s}Toe", "collar": "{s}Shoulder",
                        "shoulder": "{s}Arm", "elbow": "{s}ForeArm", "wrist": "{s}Hand"})}
    if skeleton == "cmu":  # two spine joints: spine2 is written as an extra joint name the mapping never reads
        return {"hips": "Hips", "spine1": "Spine", "spine2": "Spine1Lower", "spine3": "Spine1", "neck": "Neck",
                "head": "Head",
                **side({"hip": "{s}UpLeg", "knee": "{s}Leg", "ankle": "{s}Foot", "toe": "{s}ToeBase",
                        "collar": "{s}Shoulder", "shoulder": "{s}Arm", "elbow": "{s}ForeArm", "wrist": "{s}Hand"})}
    if skeleton == "100style":
        return {"hips": "Hips", "spine1": "Chest", "spine2": "Chest2", "spine3": "Chest3", "neck": "Neck", "head": "Head",
                **side({"hip": "{s}Hip", "knee": "{s}Knee", "ankle": "{s}Ankle", "toe": "{s}Toe", "collar": "{s}Collar",
                        "shoulder": "{s}Shoulder", "elbow": "{s}Elbow", "wrist": "{s}Wrist"})}
    if skeleton == "custom":
        return {r: f"j_{r}" for r in BODY}
    raise KeyError(skeleton)


def write_bvh(path, skeleton: str, unit: float = 1.0, up: str = "y", fps: float = 30.0, frames: int = 45) -> None:
    """A walking-forward (root translation) clip of ``BODY`` under ``skeleton``'s joint names, in file units of
    ``unit`` metres, y or z up."""
    names = _names(skeleton)

    def conv(v):
        x, y, z = np.asarray(v, dtype=float) / unit
        return (x, y, z) if up == "y" else (x, -z, y)  # a z-up file: generator (x, y, z) <- file (x, z, -y)

    children: dict[str | None, list[str]] = {}
    for r, (parent, _) in BODY.items():
        children.setdefault(parent, []).append(r)
    lines, order = ["HIERARCHY"], []

    def emit(r: str, depth: int) -> None:
        ind = "  " * depth
        head = "ROOT" if BODY[r][0] is None else "JOINT"
        lines.append(f"{ind}{head} {names[r]}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}  OFFSET {' '.join(f'{c:.6f}' for c in conv(BODY[r][1] if BODY[r][0] else (0, 0, 0)))}")
        ch = "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" if head == "ROOT" else "3 Zrotation Xrotation Yrotation"
        lines.append(f"{ind}  CHANNELS {ch}")
        order.append(r)
        kids = children.get(r, [])
        for k in kids:
            emit(k, depth + 1)
        if not kids:
            lines.extend([f"{ind}  End Site", f"{ind}  {{", f"{ind}    OFFSET 0 0 0", f"{ind}  }}"])
        lines.append(f"{ind}}}")

    emit("hips", 0)
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {1.0 / fps:.8f}"]
    for t in range(frames):
        root = conv((0.0, 0.95, 1.2 * t / fps))
        vals = [*root, 0.0, 0.0, 0.0] + [0.0] * (3 * (len(order) - 1))
        lines.append(" ".join(f"{v:.6f}" for v in vals))
    path.write_text("\n".join(lines) + "\n")


#: the SMPL-22 joint -> BODY role (a user joint map for the "custom" naming is {smpl: "j_" + role})
SMPL_ROLE = {"pelvis": "hips", "left_hip": "hipL", "right_hip": "hipR", "spine1": "spine1", "left_knee": "kneeL",
             "right_knee": "kneeR", "spine2": "spine2", "left_ankle": "ankleL", "right_ankle": "ankleR",
             "spine3": "spine3", "left_foot": "toeL", "right_foot": "toeR", "neck": "neck", "left_collar": "collarL",
             "right_collar": "collarR", "head": "head", "left_shoulder": "shoulderL", "right_shoulder": "shoulderR",
             "left_elbow": "elbowL", "right_elbow": "elbowR", "left_wrist": "wristL", "right_wrist": "wristR"}
