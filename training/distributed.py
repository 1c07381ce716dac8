"""Data-parallel training over ``torch.distributed``: one process per rank (``torchrun``), a single process by default.

Each rank collects with its own environments (or reads its own shard of the data); what must agree is made equal
by all-reduce: gradients (averaged, before clipping, so every rank takes the same step), the statistics a batch
contributes to a running normaliser, advantage normalisation, the KL that drives an adaptive learning rate. So
every rank holds the same parameters after every update, and one update at global batch B is the single-process
update at batch B (``tests/tracker/test_distributed.py`` checks both with 2 CPU processes under torchrun). Rank 0
alone writes checkpoints, curves and logs. Backend: NCCL when CUDA is used, gloo on CPU.

    torchrun --nproc_per_node 2 -m training.tracker.train ...                         # one machine, 2 ranks
    torchrun --nnodes 2 --node_rank 0|1 --nproc_per_node 8 --rdzv_backend c10d \\
        --rdzv_endpoint HOST0:29500 -m training.tracker.train ...                     # two machines, 16 ranks
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class Dist:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


_STATE = Dist()


def init(device: str = "cpu") -> Dist:
    """Join the process group torchrun set up (WORLD_SIZE, RANK, MASTER_ADDR, ...), or stay single-process."""
    global _STATE
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        _STATE = Dist()
        return _STATE
    import torch.distributed as dist

    if not dist.is_initialized():
        backend = "nccl" if str(device).startswith("cuda") and torch.cuda.is_available() else "gloo"
        dist.init_process_group(backend=backend)
    _STATE = Dist(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", "0")))
    return _STATE


def state() -> Dist:
    return _STATE


def device_for(device: str) -> str:
    """``cuda`` -> this rank's GPU (``cuda:LOCAL_RANK``) when several ranks share a machine."""
    if _STATE.enabled and str(device) == "cuda":
        return f"cuda:{_STATE.local_rank}"
    return device


def all_reduce_sum(t: torch.Tensor) -> torch.Tensor:
    if _STATE.enabled:
        import torch.distributed as dist

        dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return t


def _comm_device() -> torch.device:
    """Where a collective's tensor must live: this rank's GPU under NCCL, the CPU under gloo."""
    import torch.distributed as dist

    return torch.device("cuda", _STATE.local_rank) if dist.get_backend() == "nccl" else torch.device("cpu")


def mean_scalar(x: float) -> float:
    """The mean of a float over the ranks (each rank's value counts once)."""
    if not _STATE.enabled:
        return float(x)
    t = torch.tensor([float(x)], dtype=torch.float64, device=_comm_device())
    return float(all_reduce_sum(t).item() / _STATE.world)


def average_gradients(module: torch.nn.Module) -> None:
    """Every gradient replaced by its mean over the ranks (call between backward() and the clip / step)."""
    if not _STATE.enabled:
        return
    grads = [p.grad for p in module.parameters() if p.grad is not None]
    if not grads:
        return
    flat = torch.cat([g.reshape(-1) for g in grads])
    all_reduce_sum(flat).div_(_STATE.world)
    i = 0
    for g in grads:
        g.copy_(flat[i:i + g.numel()].view_as(g))
        i += g.numel()


def broadcast_module(module: torch.nn.Module) -> None:
    """Rank 0's parameters and buffers on every rank (after building or resuming, before the first update)."""
    if not _STATE.enabled:
        return
    import torch.distributed as dist

    with torch.no_grad():
        for t in [*module.parameters(), *module.buffers()]:
            dist.broadcast(t.data, src=0)


def global_moments(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, int]:
    """(mean, biased variance, count) over dim 0 of ``x`` concatenated across the ranks."""
    n = torch.tensor([float(x.shape[0])], dtype=torch.float64, device=x.device)
    s = x.sum(0).double()
    ss = (x.double() ** 2).sum(0)
    packed = all_reduce_sum(torch.cat([n, s, ss]))
    n_all = packed[0]
    mean = packed[1:1 + x.shape[1]] / n_all
    var = (packed[1 + x.shape[1]:] / n_all - mean**2).clamp_min(0.0)
    return mean.to(x.dtype), var.to(x.dtype), int(n_all.item())


def global_mean_std(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and (unbiased) standard deviation of all elements of ``x`` across the ranks."""
    packed = all_reduce_sum(torch.stack([torch.tensor(float(x.numel()), dtype=torch.float64, device=x.device),
                                         x.double().sum(), (x.double() ** 2).sum()]))
    n, s, ss = packed
    mean = s / n
    var = (ss - n * mean**2) / max(float(n) - 1.0, 1.0)
    return mean.to(x.dtype), var.clamp_min(0.0).sqrt().to(x.dtype)
