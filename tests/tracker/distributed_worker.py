"""Run by tests/tracker/test_distributed.py under torchrun (2 CPU ranks) and alone: PPO updates on a fixed
synthetic batch split between the ranks, then a short real training run."""
from __future__ import annotations

import sys
from pathlib import Path

import torch

from training import distributed
from training.tracker.ppo import PPO, PPOConfig
from tracker_node.policy import PolicyConfig, TrackerPolicy

B = 64  # the global batch


def fixed_batch(cfg: PolicyConfig) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(7)
    obs = torch.randn(B, cfg.obs_dim, generator=g)
    mu = 0.1 * torch.randn(B, 29, generator=g)
    act = mu + 0.3 * torch.randn(B, 29, generator=g)
    sigma = torch.full((29,), 0.3)
    logp = torch.distributions.Normal(mu, sigma).log_prob(act).sum(-1)
    return {"obs": obs, "act": act, "logp": logp, "mu": mu, "adv": torch.randn(B, generator=g),
            "ret": torch.randn(B, generator=g), "sigma": sigma}


def main(out: Path, mode: str) -> None:
    d = distributed.init("cpu")
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = PolicyConfig()
    policy = TrackerPolicy(cfg)
    distributed.broadcast_module(policy)
    ppo = PPO(policy, PPOConfig(epochs=1, minibatches=1))
    torch.save({k: v.detach().clone() for k, v in policy.state_dict().items()}, out / f"{mode}_init{d.rank}.pt")
    full = fixed_batch(cfg)
    # this rank's share of the global batch (alone: all of it)
    shard = {k: (v[d.rank::d.world] if v.dim() and v.shape[0] == B else v) for k, v in full.items()}
    for step in range(3):  # three updates, the normaliser fed each time
        ppo._update_norm(shard["obs"].numpy() + step)
        ppo.update(shard)
    torch.save({k: v.detach().clone() for k, v in policy.state_dict().items()},
               out / f"{mode}_rank{d.rank}.pt")
    if mode == "ranks":  # and a real (tiny) training run end to end under the same process group
        from training.tracker.synthetic import synthetic_reference
        from training.tracker.train import train

        train([synthetic_reference(2.0)], out / "train", iters=2, num_envs=4, nthread=1, save_every=1,
              ppo_cfg=PPOConfig(steps_per_env=8), log=lambda *a, **k: None)
        # and DAgger into a student from one expert, the same way
        from training.tracker.clusters import assign_cluster
        from training.tracker.distill import distill

        ref = synthetic_reference(2.0)
        expert = TrackerPolicy(cfg)
        with torch.no_grad():
            expert.mu.bias.fill_(0.3)
        student_out = out / "distill"
        distill([ref], {assign_cluster(ref): expert}, student_out, iters=2, num_envs=4, steps=8, batch=32, updates=4,
                buffer=256, save_every=1, log=lambda *a, **k: None)


if __name__ == "__main__":
    main(Path(sys.argv[1]), sys.argv[2])
