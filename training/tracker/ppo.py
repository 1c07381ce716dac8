"""A compact PPO (clipped objective, GAE, KL-adaptive learning rate, observation normalisation).

Written for the tracker: the policy is `tracker_node.policy.TrackerPolicy`, the one the node deploys.
Time-outs (reference end, episode limit) bootstrap from the value of the final observation; terminations
do not.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from tracker_node.policy import TrackerPolicy
from training import distributed


@dataclass(frozen=True)
class PPOConfig:
    steps_per_env: int = 24
    epochs: int = 3
    minibatches: int = 4
    gamma: float = 0.99
    lam: float = 0.95
    clip: float = 0.2
    lr: float = 1e-3
    desired_kl: float = 0.01
    entropy: float = 0.002
    value_coef: float = 1.0
    max_grad_norm: float = 1.0


class PPO:
    def __init__(self, policy: TrackerPolicy, cfg: PPOConfig = PPOConfig(), device: str = "cpu"):
        self.policy, self.cfg, self.device = policy.to(device), cfg, device
        self.opt = torch.optim.Adam(policy.parameters(), lr=cfg.lr)
        self.lr = cfg.lr

    def collect(self, env, obs: np.ndarray):
        """Roll out steps_per_env steps of every environment; returns the batch, the next obs and stats."""
        c, n = self.cfg, env.n
        T = c.steps_per_env
        obs_buf = np.zeros((T, n, obs.shape[1]), dtype=np.float32)
        act_buf = np.zeros((T, n, 29), dtype=np.float32)
        logp_buf = np.zeros((T, n), dtype=np.float32)
        mu_buf = np.zeros((T, n, 29), dtype=np.float32)
        val_buf = np.zeros((T + 1, n), dtype=np.float32)
        rew_buf = np.zeros((T, n), dtype=np.float32)
        done_buf = np.zeros((T, n), dtype=np.float32)
        ep_returns, ep_lens, terms_acc, n_term, n_trunc = [], [], {}, 0, 0
        self._update_norm(obs)
        for k in range(T):
            o = torch.as_tensor(obs, device=self.device)
            with torch.no_grad():
                d = self.policy.dist(o)
                a = d.sample()
                logp = d.log_prob(a).sum(-1)
                v = self.policy.value(o)
            a_np = a.cpu().numpy()
            next_obs, rew, done, truncated, info = env.step(a_np)
            rew = rew.astype(np.float32)
            if truncated.any():
                # bootstrap time-outs with the value of the state reached (approximated by the reset obs'
                # predecessor being unavailable: use the current value estimate of this step)
                rew[truncated] += c.gamma * v.cpu().numpy()[truncated]
            obs_buf[k], act_buf[k], logp_buf[k], val_buf[k] = obs, a_np, logp.cpu().numpy(), v.cpu().numpy()
            mu_buf[k] = d.mean.cpu().numpy()
            rew_buf[k], done_buf[k] = rew, done.astype(np.float32)
            obs = next_obs
            self._update_norm(obs)
            ep_returns += info["episode_return"].tolist()
            ep_lens += info["episode_len"].tolist()
            n_term += int(info["terminated"].sum())
            n_trunc += int(info["truncated"].sum())
            for key, val in info["terms"].items():
                terms_acc[key] = terms_acc.get(key, 0.0) + val / T
        with torch.no_grad():
            val_buf[T] = self.policy.value(torch.as_tensor(obs, device=self.device)).cpu().numpy()
        adv = np.zeros((T, n), dtype=np.float32)
        last = np.zeros(n, dtype=np.float32)
        for k in reversed(range(T)):
            nonterminal = 1.0 - done_buf[k]
            delta = rew_buf[k] + c.gamma * val_buf[k + 1] * nonterminal - val_buf[k]
            last = delta + c.gamma * c.lam * nonterminal * last
            adv[k] = last
        ret = adv + val_buf[:T]
        batch = {k: torch.as_tensor(v.reshape(T * n, *v.shape[2:]), device=self.device) for k, v in
                 dict(obs=obs_buf, act=act_buf, logp=logp_buf, mu=mu_buf, adv=adv, ret=ret).items()}
        batch["sigma"] = self.policy.log_std.detach().exp().clone()
        stats = {"reward": float(rew_buf.mean()), "episodes": len(ep_returns),
                 "episode_len": float(np.mean(ep_lens)) if ep_lens else float("nan"),
                 "terminated": n_term, "truncated": n_trunc, **{f"r_{k}": v for k, v in terms_acc.items()}}
        return batch, obs, stats

    def _update_norm(self, obs: np.ndarray) -> None:
        """The observation normaliser sees every rank's batch (all-reduced moments): it stays equal on all ranks."""
        x = torch.as_tensor(obs, device=self.device)
        if distributed.state().enabled:
            self.policy.norm.update_from_moments(*distributed.global_moments(x))
        else:
            self.policy.norm.update(x)

    def update(self, batch: dict[str, torch.Tensor], actor: bool = True) -> dict[str, float]:
        """Clipped PPO epochs over the batch. ``actor`` False: the value function alone (the policy and its learning
        rate stay as they are), a critic warm-up for a policy whose critic was never trained (a DAgger student)."""
        c = self.cfg
        N = batch["obs"].shape[0]
        if distributed.state().enabled:  # the advantages of the global batch, normalised together
            a_mean, a_std = distributed.global_mean_std(batch["adv"])
        else:
            a_mean, a_std = batch["adv"].mean(), batch["adv"].std()
        adv = (batch["adv"] - a_mean) / (a_std + 1e-8)
        mb = N // c.minibatches
        kls, pls, vls = [], [], []
        for _ in range(c.epochs):
            perm = torch.randperm(N, device=self.device)
            for s in range(c.minibatches):
                ix = perm[s * mb:(s + 1) * mb]
                d = self.policy.dist(batch["obs"][ix])
                logp = d.log_prob(batch["act"][ix]).sum(-1)
                ratio = torch.exp(logp - batch["logp"][ix])
                a = adv[ix]
                pl = -torch.min(ratio * a, ratio.clamp(1 - c.clip, 1 + c.clip) * a).mean()
                vl = (self.policy.value(batch["obs"][ix]) - batch["ret"][ix]).pow(2).mean()
                ent = d.entropy().sum(-1).mean()
                loss = (pl - c.entropy * ent if actor else 0.0) + c.value_coef * vl
                self.opt.zero_grad()
                loss.backward()
                distributed.average_gradients(self.policy)  # every rank takes the global batch's step
                torch.nn.utils.clip_grad_norm_(self.policy.parameters(), c.max_grad_norm)
                self.opt.step()
                with torch.no_grad():
                    # analytic KL(old || new) of the diagonal Gaussians: the sample estimate is too noisy
                    # at these batch sizes and kept driving the adaptive learning rate to its floor
                    s0, s1 = batch["sigma"], d.stddev
                    kl = (torch.log(s1 / s0) + (s0**2 + (batch["mu"][ix] - d.mean) ** 2) / (2 * s1**2) - 0.5
                          ).sum(-1).mean().item()
                kl = distributed.mean_scalar(kl)  # one learning rate on every rank
                kls.append(kl)
                pls.append(pl.item())
                vls.append(vl.item())
                # KL-adaptive learning rate (rsl_rl style)
                if not actor:
                    continue
                if kl > 2 * c.desired_kl:
                    self.lr = max(1e-5, self.lr / 1.5)
                elif 0 < kl < c.desired_kl / 2:
                    self.lr = min(1e-2, self.lr * 1.5)
                for g in self.opt.param_groups:
                    g["lr"] = self.lr
        return {"kl": float(np.mean(kls)), "policy_loss": float(np.mean(pls)), "value_loss": float(np.mean(vls)),
                "lr": self.lr, "action_std": float(self.policy.log_std.exp().mean().item())}
