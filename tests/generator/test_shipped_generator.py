"""The shipped generator's quality on fixed held-out actions (issue 21): the figures the product promises,
asserted with margins, so a checkpoint, sampler or conditioning change that breaks style transfer fails.

16 actions from the test split's dataset-2 content clips, each with an exemplar of another dataset-2 style
(the protocol of the evaluation's primary figure, ``training.generator.lever_eval.dataset2_actions``), the
same seeds and noise at lambda 0 and 1. Measured for the shipped checkpoints when they were committed (see
the printout and models/MODELS.md); the bounds sit well below those figures, above what a broken model
gives (the style ignored: SRA(1) ~ SRA(0) ~ 5 %).
"""
from __future__ import annotations

import numpy as np
import pytest

N_ACTIONS = 16


@pytest.fixture(scope="module")
def shipped(shared_data):
    """The fixed actions, the shipped generator and judge 1, loaded once for the module."""
    import torch

    from human_motion import eval_nets as E
    from style_gen_node.pipeline import GeneratorBundle
    from training.generator import common as C
    from training.generator.lever_eval import dataset2_actions

    torch.set_num_threads(2)
    index = C.load_index(str(shared_data), 0, None)
    actions = dataset2_actions(index, N_ACTIONS, seed=0, split="test")
    bundle = GeneratorBundle.load("models/generator")
    assert bundle.trained, bundle.info
    net, ck = E.load_eval_net("models/eval/motion_eval_net.pt")
    return index, actions, bundle, net, ck


@pytest.fixture(scope="module")
def scores(shipped):
    from human_motion import eval_nets as E
    from human_motion.features import joints_from_features
    from training.generator.lever_eval import bone_length_std_mm
    from training.generator.protocol import generate_set
    from training.generator.scores import kinematic_scores, recognition_scores

    index, actions, bundle, net, ck = shipped
    real = [index.data(c).features for c in index.clips("test") if c.dataset == "dataset-2"]
    real_emb = E.score_clips(net, real)["embedding"]
    out = {}
    for g in (0.0, 1.0):
        gen = generate_set(bundle, index, actions, g, 50)
        out[g] = {**recognition_scores(net, ck, [x["features"] for x in gen], actions, real_emb),
                  **kinematic_scores([x["joints"] for x in gen])}
    real_k = kinematic_scores([joints_from_features(index.data(a.content).features[:a.frames]) for a in actions])
    print("\nshipped generator, 16 test actions (dataset-2): " + "; ".join(
        f"lambda {g}: SRA {100 * r['SRA']:.1f} %, leakage {100 * r['SRA_content_style']:.1f} %, CRA {100 * r['CRA']:.1f} %, "
        f"FSF {r['FSF']:.4f}, contact {r['contact_fraction']:.2f}" for g, r in out.items())
        + f"; real contents: FSF {real_k['FSF']:.4f}, contact {real_k['contact_fraction']:.2f}")
    return out, real_k


def test_style_transfers_at_lambda_one_and_not_at_zero(scores):
    s, _ = scores
    assert s[1.0]["SRA"] >= s[0.0]["SRA"] + 0.25, (s[0.0]["SRA"], s[1.0]["SRA"])
    assert s[1.0]["SRA"] >= 0.35
    assert s[1.0]["SRA_content_style"] <= 0.35  # the content's own style mostly gone


def test_content_survives_the_transfer(scores):
    s, _ = scores
    assert s[0.0]["CRA"] >= 0.6 and s[1.0]["CRA"] >= 0.6


def test_generated_motion_steps_like_real_motion(scores):
    s, real = scores
    for g in (0.0, 1.0):
        assert 0.5 * real["contact_fraction"] <= s[g]["contact_fraction"] <= 1.5 * real["contact_fraction"], s[g]
        assert s[g]["FSF"] <= 4.0 * max(real["FSF"], 1e-3), (s[g]["FSF"], real["FSF"])


@pytest.fixture(scope="module")
def served(shipped):
    """The same 16 actions at lambda 1 as the node serves them (rigid skeleton, foot lock), and as decoded."""
    import dataclasses

    from human_motion.features import joints_from_features
    from style_gen_node.pipeline import PRODUCT_SAMPLER
    from training.generator.lever_eval import bone_length_std_mm
    from training.generator.protocol import generate_set
    from training.generator.scores import kinematic_scores, recognition_scores

    index, actions, bundle, net, ck = shipped
    out = {}
    raw = dataclasses.replace(PRODUCT_SAMPLER, foot_lock=False, rigid=False, smooth=0.0)  # as decoded
    for name, sampler in (("locked", PRODUCT_SAMPLER), ("unlocked", raw)):
        gen = generate_set(bundle, index, actions, 1.0, None, sampler=sampler)
        out[name] = {**recognition_scores(net, ck, [x["features"] for x in gen], actions, None),
                     **kinematic_scores([x["joints"] for x in gen]),
                     "bone_mm": float(np.mean([bone_length_std_mm(x["joints"]) for x in gen])),
                     "agree": max(float(np.abs(joints_from_features(x["features"]) - x["joints"]).max()) for x in gen)}
    real = kinematic_scores([joints_from_features(index.data(a.content).features[:a.frames]) for a in actions])
    print("\nserved at lambda 1: " + "; ".join(f"{k}: SRA {100 * r['SRA']:.1f} %, CRA {100 * r['CRA']:.1f} %, FSF "
                                              f"{r['FSF']:.4f}, J_pos {r['J_pos']:.3f}, bone-length std "
                                              f"{r['bone_mm']:.2f} mm" for k, r in out.items())
          + f"; real contents FSF {real['FSF']:.4f}, J_pos {real['J_pos']:.3f}")
    return out, real


def test_the_served_motion_does_not_skate_and_keeps_its_style(served):
    s, real = served
    assert s["unlocked"]["FSF"] > 1.5 * real["FSF"]  # the denoiser alone slides its stance feet...
    assert s["locked"]["FSF"] <= 0.5 * real["FSF"]    # ...the served motion does not
    assert abs(s["locked"]["SRA"] - s["unlocked"]["SRA"]) <= 1 / N_ACTIONS  # the lock leaves the style alone
    assert abs(s["locked"]["CRA"] - s["unlocked"]["CRA"]) <= 1 / N_ACTIONS
    # the served pose is low-passed (Sampler.smooth): the decoded motion's jerk is well above real clips' (measured
    # 1.29x), the served one keeps less than half of that excess and stays within 1.2x
    assert s["unlocked"]["J_pos"] > 1.15 * real["J_pos"]
    assert s["locked"]["J_pos"] - real["J_pos"] < 0.5 * (s["unlocked"]["J_pos"] - real["J_pos"])
    assert s["locked"]["J_pos"] <= 1.2 * real["J_pos"]


def test_the_served_skeleton_is_rigid_and_its_features_say_so(served):
    s, _ = served
    assert s["unlocked"]["bone_mm"] > 3.0   # the decoder's bones stretch and shrink within a motion...
    assert s["locked"]["bone_mm"] <= 0.1     # ...the served ones do not (issue target: <= 1 mm)
    assert s["locked"]["agree"] <= 1e-4      # and the served features decode to the served joints
