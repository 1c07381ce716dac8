"""Tracker training throughput: PPO collection on both cores and where its time goes."""
from __future__ import annotations

import time

import numpy as np
import torch

from training.tracker.env import EnvConfig, TrackingEnv
from training.tracker.ppo import PPO, PPOConfig
from training.tracker.synthetic import synthetic_reference
from tracker_node.policy import TrackerPolicy
from tracker_node.reference import ReferenceBank


def control_tick_us(estimator: str) -> float:
    """Median wall time of one deployed control tick (`TrackingController.step`: the pose estimate, the observation,
    the policy) over one offline rollout of a synthetic reference (`tracker_node.offline.run_rollout`, no
    randomisation or pushes), one thread."""
    from g1_sim_bridge.sim import G1Sim
    from styleg1_common.paths import deployed_tracker_policy
    from tracker_node.controller import TrackingController
    from tracker_node.offline import RolloutConfig, run_rollout

    ctl = TrackingController.from_checkpoint(deployed_tracker_policy(), estimator)
    times, step = [], ctl.step

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        res = step(*args, **kwargs)
        times.append(time.perf_counter() - t0)
        return res

    ctl.step = timed
    run_rollout(G1Sim(), ctl, synthetic_reference(8.0), seed=0, cfg=RolloutConfig(randomize=False, push_velocity=0.0))
    return float(np.median(times) * 1e6)


def run(num_envs: int = 192, steps: int = 48, rounds: int = 3) -> list[tuple[str, float, str]]:
    torch.set_num_threads(1)
    ticks = [("tracker_control_tick_us", control_tick_us("learned"), "us per 50 Hz control tick (deployed: policy + "
              "leg odometry with the learned slip correction; median, one thread)"),
             ("tracker_control_tick_us_kinematic", control_tick_us("kinematic"), "us per control tick with leg "
              "odometry alone")]
    bank = ReferenceBank([synthetic_reference(6.0)])
    n = num_envs * steps
    # the training model (sparse constraint Jacobian) against the dense one it replaced, interleaved
    # in this process: single timings on this shared machine spread by +-25 %
    rates: dict[str, list[float]] = {"sparse": [], "auto": []}
    runs = {}
    for jac in rates:
        env = TrackingEnv(bank, EnvConfig(num_envs=num_envs, nthread=2, jacobian=jac))
        ppo = PPO(TrackerPolicy(env.pcfg), PPOConfig(steps_per_env=steps))
        obs = env.observe()
        ppo.collect(env, obs)  # warm-up
        runs[jac] = [env, ppo, obs]
    for _ in range(rounds):
        for jac, r in runs.items():
            t0 = time.perf_counter()
            batch, r[2], _ = r[1].collect(r[0], r[2])
            rates[jac].append(n / (time.perf_counter() - t0))
    env, ppo, obs = runs["sparse"]
    policy = ppo.policy
    t_collect = n / float(np.median(rates["sparse"]))
    # components, same sizes, same process
    targets = np.repeat(env.table.default_pose[None], num_envs, 0)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.sim.step(targets)
    t_phys = time.perf_counter() - t0
    zero = np.zeros((num_envs, 29))
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(zero)
    t_env = time.perf_counter() - t0
    o = torch.as_tensor(obs)
    t0 = time.perf_counter()
    for _ in range(steps):
        with torch.no_grad():
            d = policy.dist(o)
            d.log_prob(d.sample()).sum(-1)
            policy.value(o)
    t_pol = time.perf_counter() - t0
    t0 = time.perf_counter()
    ppo.update(batch)
    t_upd = time.perf_counter() - t0
    total = t_collect
    return ticks + [
        ("train_env_steps_per_s", n / t_collect, f"env-steps/s (PPO collection, {num_envs} envs, 2 physics threads, "
         f"median of {rounds})"),
        ("train_env_steps_per_s_dense_jacobian", float(np.median(rates["auto"])),
         "env-steps/s (the same with the dense Jacobian it replaced, interleaved)"),
        ("train_env_speedup_sparse_vs_dense", float(np.median(rates["sparse"]) / np.median(rates["auto"])), "x"),
        ("train_time_share_physics", t_phys / total, "of collection (MuJoCo batch step, 4x5 ms)"),
        ("train_time_share_obs_reward", max(t_env - t_phys, 0.0) / total, "of collection (observation, reward, resets)"),
        ("train_time_share_policy", t_pol / total, "of collection (actor + critic forward, sampling)"),
        ("train_update_s_per_sample_us", t_upd / n * 1e6, "us per sample (3 epochs x 4 minibatches)"),
    ]
