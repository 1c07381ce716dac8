"""Motion data layer: data-pipeline throughput and the BVH -> 263 -> J(.) round trip on real clips."""
from __future__ import annotations

import time

import numpy as np
import torch

from human_motion import dataset as D
from training import datasets as TD
from human_motion import features as F


def run() -> list[tuple[str, float, str]]:
    torch.set_num_threads(1)
    index = D.MotionIndex.build()
    t0 = time.perf_counter()
    index.preload()
    load_s = time.perf_counter() - t0
    ds = TD.StyleTransferDataset(index, "train", window=196, exemplar_len=60)
    loader = torch.utils.data.DataLoader(ds, batch_size=32, shuffle=True, num_workers=0)
    next(iter(loader))  # warm the normalised-feature cache
    n, t0 = 0, time.perf_counter()
    for epoch in range(3):
        ds.set_epoch(epoch)
        for batch in loader:
            n += len(batch["style"])
    rate = n / (time.perf_counter() - t0)

    errs = []
    for c in index.clips("test"):  # held-out clips of both parts
        joints = index.data(c).joints.astype(np.float64)
        target = F.canonicalize(joints)[:-1]
        rec = F.recover_from_ric(torch.from_numpy(index.data(c).features)).double().numpy()
        errs.append(np.linalg.norm(rec - target, axis=-1).mean())
    return [
        ("data_samples_per_s", rate, f"samples/s (StyleTransferDataset train, 196-frame content + 60-frame "
                                     f"exemplar, batch 32, 1 thread, {len(ds)} clips)"),
        ("roundtrip_joint_error_cm", float(np.mean(errs)) * 100, f"cm (mean over {len(errs)} test clips, "
                                                                 f"max clip {max(errs) * 100:.2e} cm)"),
        ("clip_load_s", load_s, f"s ({len(index.all_clips)} clips, BVH or feature cache)"),
    ]


if __name__ == "__main__":
    for key, value, unit in run():
        print(f"{key}: {value:.4g} {unit}")
