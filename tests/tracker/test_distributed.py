"""Tracker PPO under torchrun with 2 CPU processes (gloo): the ranks hold identical parameters after every update,
and an update at global batch B equals the single-process update at batch B; PPO training and DAgger distillation
run end to end under the same launcher, rank 0 writing checkpoints and curves."""
from __future__ import annotations

import csv
import os
import socket
import subprocess
import sys
from pathlib import Path

import torch

WORKER = Path(__file__).with_name("distributed_worker.py")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_ranks_match_each_other_and_the_single_process_update(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("WORLD_SIZE", None)
    subprocess.run([sys.executable, str(WORKER), str(tmp_path), "single"], check=True, env=env, timeout=300)
    subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_addr",
                    "127.0.0.1", "--master_port", str(free_port()), str(WORKER), str(tmp_path), "ranks"],
                   check=True, env=env, timeout=600)
    single = torch.load(tmp_path / "single_rank0.pt", weights_only=True)
    r0 = torch.load(tmp_path / "ranks_rank0.pt", weights_only=True)
    r1 = torch.load(tmp_path / "ranks_rank1.pt", weights_only=True)
    worst = 0.0
    for k in single:
        assert torch.equal(r0[k], r1[k]), f"{k} differs between the ranks"
        worst = max(worst, float((r0[k] - single[k]).abs().max()))
    init = torch.load(tmp_path / "single_init0.pt", weights_only=True)
    moved = max(float((single[k] - init[k]).abs().max()) for k in single if k.endswith(("weight", "bias")))
    print(f"\n2 ranks vs one process, 3 Adam updates at global batch 64: largest parameter difference {worst:.2e} "
          f"(the updates moved parameters by up to {moved:.2e}; float32 sums in another order)")
    assert moved > 1e-3 and worst < 0.02 * moved
    # the real training run: rank 0 wrote the checkpoint and curves, counting both ranks' samples
    rows = list(csv.DictReader(open(tmp_path / "train" / "curves.csv")))
    assert len(rows) == 2 and int(rows[0]["samples"]) == 2 * 4 * 8
    assert (tmp_path / "train" / "checkpoint.pt").is_file()
    rows = list(csv.DictReader(open(tmp_path / "distill" / "curves.csv")))
    assert len(rows) == 2 and int(rows[-1]["samples"]) == 2 * 2 * 8 * 4  # iterations x ranks x steps x envs
    assert (tmp_path / "distill" / "policy.pt").is_file()
