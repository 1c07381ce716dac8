"""Scores of a generated set: kinematic figures on the decoded joints (FSF, A_pos, J_pos, contact frames,
floor-aligned first) and recognition by a judge (SRA, leakage, CRA, FMD)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from styleg1_common.paths import JUDGES as _JUDGES

from .protocol import Action


def floor_aligned(joints: np.ndarray) -> np.ndarray:
    """Shift a clip vertically so its lowest foot joint touches y = 0: the paper's contact rule uses an
    absolute 5 cm height, and a generated motion floating 6 cm up would otherwise have no contact frame
    at all (FSF 0 by construction). Real and generated clips get the same treatment."""
    from human_motion.metrics import FEET

    j = np.asarray(joints, dtype=np.float64).copy()
    j[..., 1] -= j[:, list(FEET), 1].min()
    return j


def per_action_kinematics(joints: list[np.ndarray], fps: float = 20.0) -> dict[str, np.ndarray]:
    """FSF / A_pos / J_pos of each clip (floor-aligned), for paired comparisons on the same actions."""
    from human_motion import metrics as M

    al = [floor_aligned(j) for j in joints]
    fsf = [M.foot_sliding_factor(j, fps, "y") for j in al]
    return {"FSF": np.array([r.fsf for r in fsf]), "A_pos": np.array([M.a_pos(j, fps) for j in al]),
            "J_pos": np.array([M.j_pos(j, fps) for j in al]),
            "contact_pairs": np.array([sum(r.pairs) for r in fsf])}


def paired(cache: Path, a: str, b: str, n: int) -> dict | None:
    """How often run ``a`` beats run ``b`` (lower value) on the same action, per kinematic metric."""
    fa, fb = cache / f"{a}.npz", cache / f"{b}.npz"
    if not (fa.is_file() and fb.is_file()):
        return None
    za, zb = np.load(fa), np.load(fb)
    ka = per_action_kinematics([za[f"j{i}"] for i in range(n)])
    kb = per_action_kinematics([zb[f"j{i}"] for i in range(n)])
    out = {k: {"lower": int((ka[k] < kb[k]).sum()), "equal": int((ka[k] == kb[k]).sum()), "of": n,
               "mean_diff": float((ka[k] - kb[k]).mean())} for k in ("FSF", "A_pos", "J_pos")}
    # FSF is 0 by construction for a clip without a foot-contact pair (nothing can slide), so its mean over
    # all actions rewards a model for losing contacts; compare it where both clips have contact pairs too
    both = (ka["contact_pairs"] > 0) & (kb["contact_pairs"] > 0)
    out["FSF"].update({"both_defined": int(both.sum()),
                       "mean_a_defined": float(ka["FSF"][both].mean()) if both.any() else float("nan"),
                       "mean_b_defined": float(kb["FSF"][both].mean()) if both.any() else float("nan"),
                       "lower_defined": int((ka["FSF"][both] < kb["FSF"][both]).sum())})
    return out


def kinematic_scores(joints: list[np.ndarray], fps: float = 20.0) -> dict:
    from human_motion import metrics as M

    al = [floor_aligned(j) for j in joints]
    contact = [M.contact_frames(j[:, list(M.FEET)], "y").mean() for j in al]
    return {"FSF": float(np.mean([M.fsf(j, fps, "y") for j in al])),
            "A_pos": float(np.mean([M.a_pos(j, fps) for j in al])),
            "J_pos": float(np.mean([M.j_pos(j, fps) for j in al])),
            "contact_fraction": float(np.mean(contact))}


def recognition_scores(net, ck: dict, feats: list[np.ndarray], actions: list[Action], real_emb: np.ndarray | None) -> dict:
    """SRA / leakage / CRA by judge ``net``, and FMD against ``real_emb`` (None: FMD not computed)."""
    from human_motion import eval_nets as E

    styles, contents = list(ck["styles"]), list(ck["contents"])
    sc = E.generation_scores(net, feats, [styles.index(a.target_style) for a in actions],
                             [styles.index(a.content_style) for a in actions],
                             [contents.index(a.content_label) for a in actions])
    return {"FMD": E.fmd(sc["embedding"], real_emb) if real_emb is not None else float("nan"), "CRA": sc["CRA"],
            "SRA": sc["SRA"],
            "SRA_content_style": sc["SRA_content_style"]}


JUDGES = tuple(Path(j) for j in _JUDGES)  # styleg1_common.paths.JUDGES


def load_judges(paths=JUDGES) -> list[tuple]:
    """(net, checkpoint) of every judge checkpoint that exists (judge 1 = the conv evaluation network)."""
    from human_motion import eval_nets as E

    return [E.load_eval_net(p) for p in paths if Path(p).is_file()]


def style_hits(net, ck: dict, feats: list[np.ndarray], style_names: list[str]) -> float:
    """Share of motions whose style the judge recognises as the given one (clip level, as SRA)."""
    from human_motion import eval_nets as E

    styles = list(ck["styles"])
    pred = E.score_clips(net, [np.asarray(f, dtype=np.float32) for f in feats])["style_logits"].argmax(-1)
    return float(np.mean([p == styles.index(s) for p, s in zip(pred, style_names)]))

