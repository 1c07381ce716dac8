"""Request validation and handling of the generate service (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gen_helpers import short_bvh
from style_gen_node.service import GeneratorService, Request, ServiceConfig

torch.set_num_threads(1)


@pytest.fixture()
def svc(tiny_dir, tmp_path, shared_bvh):
    roots = [shared_bvh.parents[3], tmp_path / "user"]
    (tmp_path / "user").mkdir()
    return GeneratorService.from_model_dir(tiny_dir, ServiceConfig(allowed_roots=roots))


def test_good_requests(svc, shared_bvh):
    r = svc.handle(Request("walk", "proud", 1.0, 0, 10, 2.5))
    assert r.success, r.message
    assert r.num_frames == 50 and r.positions.shape == (50, 22, 3) and r.features.shape == (50, 263)
    assert np.isfinite(r.positions).all() and r.fps == 20.0
    assert r.content == "walk" and r.style == "proud" and r.seed == 0
    # duration 0 = the content's whole length (6 s in the test library)
    assert svc.handle(Request("walk", "proud", 0.5, 1, 5, 0.0)).num_frames == 120
    # BVH exemplar and BVH content from an allowed root
    r = svc.handle(Request(str(shared_bvh), "proud", 2.0, 3, 5, 3.0))
    assert r.success and r.num_frames == 60, r.message
    r = svc.handle(Request("walk", str(shared_bvh), 2.0, 3, 5))
    assert r.success, r.message
    # same seed -> same motion; another seed -> another motion
    a = svc.handle(Request("walk", "proud", 2.0, 7, 5, 2.0)).positions
    b = svc.handle(Request("walk", "proud", 2.0, 7, 5, 2.0)).positions
    c = svc.handle(Request("walk", "proud", 2.0, 8, 5, 2.0)).positions
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_the_data_sets_own_style_names_resolve_to_the_library_ids(svc):
    from style_gen_node.service import canonical_style

    assert [canonical_style(n) for n in ("tired", "old", "childish", "masculinity", "Proud", "shy")] == \
        ["exhausted", "elderly", "youthful", "masculine", "proud", "shy"]
    lib = svc.bundle.library["styles"]
    for raw, unified in (("tired", "exhausted"), ("old", "elderly"), ("childish", "youthful")):
        if unified not in lib:
            continue
        r = svc.handle(Request("walk", raw, 1.0, 0, 5, 2.0))
        assert r.success, r.message
        assert np.array_equal(r.positions, svc.handle(Request("walk", unified, 1.0, 0, 5, 2.0)).positions)


@pytest.mark.parametrize("req, text", [
    (Request("jog", "proud"), "unknown content id 'jog'"),
    (Request("walk", "shy"), "unknown style id 'shy'"),
    (Request("", "proud"), "content is empty"),
    (Request("walk", "proud", float("nan")), "style_intensity is nan"),
    (Request("walk", "proud", -0.5), "style_intensity -0.5 out of range"),
    (Request("walk", "proud", 7.0), "out of range [0, 5]"),
    (Request("walk", "proud", 1.0, -1), "seed -1"),
    (Request("walk", "proud", 1.0, 0, 1001), "steps 1001 out of range"),
    (Request("walk", "proud", 1.0, 0, 0, float("inf")), "duration_s inf"),
    (Request("walk", "proud", 1.0, 0, 0, -1.0), "duration_s -1"),
    (Request("walk", "proud", 1.0, 0, 0, 8.0), "longer than the content"),
    (Request("walk", "proud", 1.0, 0, 0, 11.0), "exceeds the generator's maximum"),
    (Request("walk", "proud", 1.0, 0, 0, 0.3), "shorter than the minimum"),
    (Request("walk", "/etc/hostname"), "outside the allowed roots"),
    (Request("walk", "../../../etc/x.bvh"), "outside the allowed roots"),
])
def test_bad_requests_are_refused_with_a_clear_message(svc, req, text):
    r = svc.handle(req)
    assert not r.success and text in r.message, r.message
    assert r.positions is None


def test_bad_bvh_files(svc, tmp_path, shared_bvh):
    user = tmp_path / "user"
    (user / "junk.bvh").write_text("not a bvh at all\n")
    r = svc.handle(Request("walk", str(user / "junk.bvh")))
    assert not r.success and "unreadable" in r.message
    r = svc.handle(Request("walk", str(user / "missing.bvh")))
    assert not r.success and "not found" in r.message
    short = short_bvh(shared_bvh, user / "short.bvh", 12)  # 0.4 s at 30 fps
    r = svc.handle(Request("walk", str(short)))
    assert not r.success and "too short" in r.message, r.message
    r = svc.handle(Request(str(short), "proud"))
    assert not r.success and "too short" in r.message
    assert svc.handle(Request("walk", "proud", 1.0, 0, 5)).success  # still serving


def test_untrained_or_missing_checkpoints_are_refused(untrained_dir, tmp_path):
    s = GeneratorService.from_model_dir(untrained_dir)
    r = s.handle(Request("walk", "proud"))
    assert not r.success and r.message.startswith("generator not trained:") and "python -m training.generator" in r.message
    s = GeneratorService.from_model_dir(tmp_path / "nothing")
    r = s.handle(Request("walk", "proud"))
    assert not r.success and r.message.startswith("generator not trained:") and "missing" in r.message
    # scalar validation still comes first
    assert "style_intensity is nan" in s.handle(Request("walk", "proud", math.nan)).message


def test_mismatched_checkpoint_set_is_refused(tiny_dir, tmp_path):
    import shutil

    from gen_helpers import write_tiny_checkpoints

    other = write_tiny_checkpoints(tmp_path / "other", trained=True, seed=1, library=False)
    shutil.copy(other / "vae.pt", tiny_dir / "vae.pt")  # denoiser + library now belong to another VAE
    r = GeneratorService.from_model_dir(tiny_dir).handle(Request("walk", "proud"))
    assert not r.success and "generator not trained" in r.message and "other VAE" in r.message


def test_exemplars_from_other_skeletons_and_a_user_joint_map(svc, tmp_path):
    """A Mixamo (cm, y up, 60 fps) and a 100STYLE (cm, z up) exemplar are accepted as style; an unknown skeleton is
    refused naming the closest known one and its missing joints, and accepted once a joint map sits beside it."""
    import json

    from bvh_writer import SMPL_ROLE, write_bvh

    user = tmp_path / "user"
    write_bvh(user / "mixamo.bvh", "mixamo", unit=0.01, up="y", fps=60.0, frames=180)
    write_bvh(user / "s100.bvh", "100style", unit=0.01, up="z", fps=30.0, frames=90)
    for f in ("mixamo.bvh", "s100.bvh"):
        r = svc.handle(Request("walk", str(user / f), 1.0, 0, 5, 2.0))
        assert r.success, r.message
    write_bvh(user / "custom.bvh", "custom", unit=0.01, fps=30.0, frames=90)
    r = svc.handle(Request("walk", str(user / "custom.bvh"), 1.0, 0, 5, 2.0))
    assert not r.success and "skeleton not recognised" in r.message and "custom.joints.json" in r.message, r.message
    roles = SMPL_ROLE
    (user / "custom.joints.json").write_text(json.dumps({k: f"j_{v}" for k, v in roles.items()}))
    r = svc.handle(Request("walk", str(user / "custom.bvh"), 1.0, 0, 5, 2.0))
    assert r.success, r.message


def test_blended_styles(svc, shared_bvh):
    """``proud*0.7 + exhausted*0.3``: shares that sum to 1 (none given: equal), the weight-1 blend is the style itself,
    bad blends refused."""
    import torch

    from style_gen_node.blend import blend_embeddings, parse_blend

    assert parse_blend("proud*0.7 + tired*0.3") == [("proud", 0.7), ("tired", 0.3)]
    assert parse_blend("proud + elderly") == [("proud", 0.5), ("elderly", 0.5)]
    e1, e2 = torch.nn.functional.normalize(torch.randn(2, 16), dim=-1)
    m = blend_embeddings([e1, e2], [0.5, 0.5])
    assert torch.isclose(m.norm(), torch.tensor(1.0)) and torch.allclose(blend_embeddings([e1, e2], [1.0, 0.0]), e1)
    a, b = "proud", str(shared_bvh)  # the test library has one style; a BVH exemplar is the other component
    # the condition the denoiser gets (the tiny test model's adaLN-Zero blocks ignore the style, so compare
    # conditions, not outputs): the blend of the components' embeddings, the weight-1 blend the style itself
    pure = svc.resolve_style(a).embedding
    ex = svc.bundle.style_embedding(svc.resolve(b, "style").features).cpu()
    torch.testing.assert_close(svc.resolve_style(f"{a}*1 + {b}*0").embedding, pure)
    mixed = svc.resolve_style(f"{a}*0.5 + {b}*0.5")
    torch.testing.assert_close(mixed.embedding, blend_embeddings([pure, ex], [0.5, 0.5]))
    assert not torch.allclose(mixed.embedding, pure)
    r = svc.handle(Request("walk", f"{a}*0.5 + {b}*0.5", 1.0, 0, 5, 2.0))
    assert r.success and r.style == f"{a}*0.50 + {b}*0.50", r.message
    for bad, text in ((f"{a}*-1 + {b}*2", ">= 0"), (f"{a}*x + {b}", "not a number"), (f"{a}*0 + {b}*0", "no positive"),
                      (f"{a} + nosuchstyle", "unknown style id"), (f"{a}*0.7 + {b}*0.6", "sum to 1.3, not 1"),
                      (f"{a}*0.7 + {b}", "every component a share or none")):
        r = svc.handle(Request("walk", bad, 1.0, 0, 5, 2.0))
        assert not r.success and text in r.message, (bad, r.message)


def test_part_wise_style_keeps_the_content_legs(svc):
    """style_parts="upper": the result's legs and path are the content's (to float precision), the upper body is
    the generated one; a bad part name is refused."""
    from human_motion.features import joints_from_features
    from human_motion.parts import LEG_JOINTS, UPPER_JOINTS, compose

    whole = svc.handle(Request("walk", "proud", 2.0, 0, 5, 2.0))
    upper = svc.handle(Request("walk", "proud", 2.0, 0, 5, 2.0, style_parts="upper"))
    assert whole.success and upper.success and "upper body only" in upper.message, upper.message
    content = svc.bundle.stats.denormalize(svc.resolve("walk", "content").features[:40].numpy().astype(np.float64))
    jc, ju = joints_from_features(content), joints_from_features(upper.features.astype(np.float64))
    np.testing.assert_allclose(ju[:, list(LEG_JOINTS)], jc[:, list(LEG_JOINTS)], atol=1e-4)
    np.testing.assert_allclose(upper.features, compose(content, whole.features.astype(np.float64), "upper"), atol=1e-4)
    assert not np.allclose(ju[:, list(UPPER_JOINTS)], jc[:, list(UPPER_JOINTS)], atol=1e-4)
    r = svc.handle(Request("walk", "proud", 1.0, 0, 5, 2.0, style_parts="arms"))
    assert not r.success and "style_parts 'arms'" in r.message
