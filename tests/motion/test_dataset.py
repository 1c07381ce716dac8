"""Clip index, label vocabulary, split (deterministic, disjoint by take), cache and torch datasets."""

from __future__ import annotations

import json
import random
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import torch

from human_motion import dataset as D
from human_motion import labels as L
from training import datasets as TD
from human_motion.features import FEATURE_DIM, FeatureStats

REPO_ROOT = Path(__file__).resolve().parents[2]
SPLIT_JSON = REPO_ROOT / "models" / "eval" / "split.json"


@pytest.fixture(scope="module")
def clips(shared_data: Path) -> list[L.Clip]:
    return D.build_index(shared_data)


@pytest.fixture(scope="module")
def small_index(clips) -> D.MotionIndex:
    """A few clips per style (two parts, all splits) with the real split, for fast dataset tests."""
    split = D.make_split(clips, seed=0)
    keep, seen = [], defaultdict(int)
    for c in clips:
        if seen[(c.style, split[c.key])] < (3 if split[c.key] == "train" else 2):
            seen[(c.style, split[c.key])] += 1
            keep.append(c)
    return D.MotionIndex(keep, {c.key: split[c.key] for c in keep}, seed=0)


def test_vocabulary_maps_synonyms_and_keeps_raw(clips):
    assert L.unify_style("old", "dataset-1") == "elderly"
    assert L.unify_style("tired", "dataset-1") == "exhausted"
    assert L.unify_style("childish", "dataset-1") == "youthful"
    assert L.unify_style("masculinity", "dataset-1") == "masculine"
    assert L.unify_style("elderly", "dataset-2") == "elderly"
    assert len(L.STYLES) == 15 and "old" not in L.STYLES
    assert L.style_id("old") == L.style_id("elderly")
    raw = {c.raw_style for c in clips if c.dataset == "dataset-1"}
    assert {"old", "tired", "childish", "masculinity"} <= raw  # raw labels kept
    assert {c.style for c in clips} == set(L.STYLES)


def test_index_matches_manifest_and_names(clips, shared_data):
    assert len(clips) == 499
    assert sum(c.dataset == "dataset-1" for c in clips) == 142
    assert sum(c.dataset == "dataset-2" for c in clips) == 357
    for c in clips:
        d, content, raw, take = L.parse_clip_name(c.path.name)
        assert (d, content, raw, take) == (c.dataset, c.content, c.raw_style, c.take)
        assert c.style == L.unify_style(raw, d)
    # the JSON sidecar labels index the cfg label files; spot-check one clip per part
    for c in (clips[0], clips[-1]):
        lab = json.loads(c.path.with_suffix(".json").read_text())
        cfg = c.path.parents[1] / "cfg"
        assert cfg.joinpath("style_label.txt").read_text().split()[lab["style"]] == f"{c.dataset}_{c.raw_style}"


def test_split_deterministic_and_disjoint_by_take(clips):
    a = D.make_split(clips, seed=0)
    shuffled = clips[:]
    random.Random(1).shuffle(shuffled)
    assert D.make_split(shuffled, seed=0) == a  # order-independent
    assert D.make_split(clips, seed=1) != a  # the seed matters
    assert set(a) == {c.key for c in clips} and set(a.values()) == {"train", "val", "test"}
    groups = defaultdict(lambda: defaultdict(set))
    for c in clips:
        groups[c.group][a[c.key]].add(c.take)
    for g, parts in groups.items():
        takes = [t for p in parts.values() for t in p]
        assert len(takes) == len(set(takes)), g  # each take in exactly one part
        if g[0] == "dataset-2":
            assert set(parts) == {"train", "val", "test"}, g  # every group has held-out takes
    for part in ("train", "val", "test"):  # every style in every part
        assert {c.style for c in clips if a[c.key] == part} == set(L.STYLES)
    d1_held = [c for c in clips if c.dataset == "dataset-1" and a[c.key] != "train"]
    train_contents = {c.content for c in clips if a[c.key] == "train"}
    assert {c.content for c in d1_held} <= train_contents
    for style in {c.raw_style for c in clips if c.dataset == "dataset-1"}:
        assert sorted(a[c.key] for c in d1_held if c.raw_style == style) == ["test", "val"]


def test_split_matches_the_recorded_one(clips):
    rec = D.split_record(clips, D.make_split(clips, seed=0), seed=0)
    assert SPLIT_JSON.is_file(), "the split record models/eval/split.json is shipped with the repo"
    shipped = json.loads(SPLIT_JSON.read_text())
    assert shipped["sha1"] == rec["sha1"] and shipped["splits"] == rec["splits"]


def test_bad_labels_and_missing_files_error_clearly(tmp_path):
    with pytest.raises(L.LabelError, match="unknown style 'sleepy'"):
        L.parse_clip_name("dataset-1_walk_sleepy_001.bvh")
    with pytest.raises(L.LabelError, match="unknown content 'fly'"):
        L.parse_clip_name("dataset-2_fly_normal_001.bvh")
    with pytest.raises(L.LabelError, match="label scheme"):
        L.parse_clip_name("walk_normal.bvh")
    with pytest.raises(L.LabelError):
        L.style_id("sleepy")
    with pytest.raises(L.LabelError):
        L.content_id("fly")
    with pytest.raises(FileNotFoundError, match="not found"):
        D.load_clip(tmp_path / "nope.bvh")
    with pytest.raises(FileNotFoundError):
        D.build_index(tmp_path / "nowhere")
    root = tmp_path / "bandai_namco_motion"
    root.mkdir()
    head = "file,dataset,content,style,take,frames,fps,seconds,content_id,style_id\n"
    (root / "manifest.csv").write_text(head + "d/dataset-1_walk_proud_001.bvh,dataset-1,walk,sad,001,10,30,1,0,0\n")
    with pytest.raises(L.LabelError, match="disagrees"):
        D.build_index(tmp_path)
    (root / "manifest.csv").write_text(head + "d/dataset-1_walk_proud_001.bvh,dataset-1,walk,proud,001,10,30,1,0,0\n")
    with pytest.raises(FileNotFoundError, match="dataset-1_walk_proud_001.bvh"):
        D.build_index(tmp_path)


def test_cache_roundtrip(clips, tmp_path, monkeypatch):
    c = next(x for x in clips if x.key == "dataset-1_bow_happy_001")
    first = D.load_clip(c, tmp_path)
    assert first.joints.shape[1:] == (22, 3) and first.features.shape == (len(first.joints) - 1, FEATURE_DIM)
    monkeypatch.setattr(D.B, "load_bvh_smpl22", lambda *a, **k: (_ for _ in ()).throw(AssertionError("not cached")))
    again = D.load_clip(c, tmp_path)
    np.testing.assert_array_equal(first.features, again.features)


def test_feature_stats_from_train_only(small_index, tmp_path):
    idx = D.MotionIndex(small_index.all_clips, small_index.split, cache_dir=None)
    stats = idx.feature_stats("train")
    ref = FeatureStats.compute([idx.data(c).features for c in idx.clips("train")])
    np.testing.assert_allclose(stats.mean, ref.mean, rtol=1e-6, atol=1e-6)
    everything = FeatureStats.compute([idx.data(c).features for c in idx.clips()])
    assert not np.allclose(stats.mean, everything.mean)


def test_style_transfer_items(small_index):
    for split in ("train", "test"):
        ds = TD.StyleTransferDataset(small_index, split, window=196, exemplar_len=60)
        by_key = {c.key: c for c in small_index.all_clips}
        for i in range(len(ds)):
            it = ds[i]
            assert it["content"].shape == (196, FEATURE_DIM) and it["content"].dtype == torch.float32
            assert it["exemplar"].shape == (60, FEATURE_DIM)
            assert int(it["mask"].sum()) == int(it["length"]) > 0
            torch.testing.assert_close(it["traj"], it["content"][:, 0:3])
            assert not it["content"][~it["mask"]].any()
            assert it["exemplar_key"] != it["content_key"]  # another clip ...
            ex = by_key[it["exemplar_key"]]
            assert ex.style_id == int(it["style"]) == int(it["content_style"])  # ... of the target style
            assert small_index.split[ex.key] == it["exemplar_split"]
            assert int(it["content_label"]) == by_key[it["content_key"]].content_id
    ds = TD.StyleTransferDataset(small_index, "train", target="random", seed=3)
    batch = torch.utils.data.default_collate([ds[i] for i in range(len(ds))])
    assert (batch["style"] != batch["content_style"]).all()
    for k, s in zip(batch["exemplar_key"], batch["style"]):
        assert small_index.clip(k).style_id == int(s)
    ds.set_epoch(0)
    a = ds[1]
    ds.set_epoch(0)
    assert a["exemplar_key"] == ds[1]["exemplar_key"]  # deterministic per (seed, epoch, index)
    with pytest.raises(ValueError):
        TD.StyleTransferDataset(small_index, "train", target="nonsense")
    lone = small_index.clips("train")[0]  # a style with a single clip has no exemplar: clear error
    one = TD.StyleTransferDataset(D.MotionIndex([lone], {lone.key: "train"}), "train")
    with pytest.raises(ValueError, match="no exemplar clip of style"):
        one[0]


def test_paired_items_take_the_content_from_another_style_of_the_same_content(small_index):
    ds = TD.StyleTransferDataset(small_index, "train", window=196, exemplar_len=60, pair_prob=1.0, seed=1)
    by_key = {c.key: c for c in small_index.all_clips}
    paired = 0
    for i in range(len(ds)):
        it = ds[i]
        tgt, src = by_key[it["content_key"]], by_key[it["source_key"]]
        assert int(it["source_mask"].sum()) > 0 and not it["source"][~it["source_mask"]].any()
        assert int(it["style"]) == tgt.style_id  # the target is still the content clip in its own style
        if ds.partners(tgt):  # every clip with a partner is paired at pair_prob 1
            paired += 1
            assert src.key != tgt.key and src.content == tgt.content and src.dataset == tgt.dataset
            assert src.style_id != tgt.style_id == int(it["style"]) and int(it["source_style"]) == src.style_id
        else:
            assert src.key == tgt.key
            torch.testing.assert_close(it["source"], it["content"])
    assert paired > 0
    plain = TD.StyleTransferDataset(small_index, "train", window=196, exemplar_len=60)  # default: no pairing
    assert all(plain[i]["source_key"] == plain[i]["content_key"] for i in range(len(plain)))
    with pytest.raises(ValueError, match="pair_prob"):
        TD.StyleTransferDataset(small_index, "train", pair_prob=1.5)


def test_window_dataset(small_index):
    tr = TD.MotionWindowDataset(small_index, "train", window=60, samples_per_epoch=32)
    b = tr.batch(range(32))
    assert b["features"].shape == (32, 60, FEATURE_DIM) and b["mask"].shape == (32, 60)
    assert (b["mask"].sum(1) >= 1).all()
    tr.set_epoch(1)
    b1 = tr.batch(range(32))
    tr.set_epoch(1)
    torch.testing.assert_close(tr.batch(range(32))["features"], b1["features"])
    ev = TD.MotionWindowDataset(small_index, "test", window=60, stride=30)
    assert not ev.train and len(ev) == len(ev.windows) >= len(ev.clips)
    for ci, c in enumerate(ev.clips):  # the windows cover every frame of every clip
        T = small_index.data(c).num_frames
        covered = np.zeros(T, bool)
        for cj, s, n in ev.windows:
            if cj == ci:
                covered[s:s + n] = True
        assert covered.all()
    with pytest.raises(ValueError, match="unknown split"):
        small_index.clips("holdout")
