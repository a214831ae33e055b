"""D3QN speed on this CPU: the whole training loop against a plain fp32 PyTorch DQN loop of the same size.

    OMP_NUM_THREADS=1 python benchmarks/bench_d3qn.py [--env PongNoFrameskip-v4] [--steps 4000] [--threads 1]

Both loops learn on the same game with the same network (Nature torso + dueling head), batch 32, one update
per 4 agent steps, after the same warm-up. They differ only in engineering:

| plain fp32 loop                                   | seeklib's ``train_d3qn``                               |
|---------------------------------------------------|--------------------------------------------------------|
| one game, one forward pass per action             | ``num_envs`` games in ale-py's C++ vector env, batched |
| full (4, 84, 84) stacks for obs and next_obs      | each frame stored once, stacks rebuilt by index        |
| uniform ``np.random.randint`` sampling            | prioritized sampling on the vectorised sum tree, n-step |
| fp32 NCHW convolutions                            | bf16 autocast + channels-last (oneDNN / AMX)           |

It prints agent steps per second (wall clock, and per CPU second of this process, which other load on a
shared machine does not distort) of both loops side by side, their ratio, and the time of one update
(sample excluded) at batch 32: plain fp32, with the fused Adam kernel, channels-last, and bf16 autocast.
bf16 only pays on CPUs with native bf16 (AMX / AVX-512-BF16); on AVX2 it is emulated and slower, which is
why ``D3QNConfig(precision="auto")`` checks the CPU first.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch
import torch.nn.functional as F


def plain_fp32_loop(env_id: str, steps: int, warmup: int, seed: int = 0) -> tuple[float, float]:
    """A textbook DQN loop (CleanRL-style) with the same net: agent steps per wall second and per CPU second."""
    from seeklib.agents.d3qn import double_dqn_targets
    from seeklib.envs.atari import make_atari
    from seeklib.nets.atari import DuelingQNetwork

    env = make_atari(env_id, train=True)
    n_act = env.action_space.n
    q, q_t = DuelingQNetwork(n_act), DuelingQNetwork(n_act)
    q_t.load_state_dict(q.state_dict())
    opt = torch.optim.Adam(q.parameters(), lr=1e-4, eps=1.5e-4)
    cap = warmup + steps + 10
    obs_buf = np.zeros((cap, 4, 84, 84), np.uint8)
    next_buf = np.zeros((cap, 4, 84, 84), np.uint8)
    act_buf, rew_buf, term_buf = np.zeros(cap, np.int64), np.zeros(cap, np.float32), np.zeros(cap, np.float32)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    n = 0
    t0 = None
    for t in range(warmup + steps):
        if t == warmup:
            t0, c0 = time.perf_counter(), time.process_time()
        if rng.random() < 0.1:
            a = int(rng.integers(n_act))
        else:
            with torch.no_grad():
                a = int(q(torch.as_tensor(obs).unsqueeze(0)).argmax())
        nxt, r, te, tr, _ = env.step(a)
        obs_buf[n], next_buf[n], act_buf[n], rew_buf[n], term_buf[n] = obs, nxt, a, r, te
        n += 1
        obs = env.reset()[0] if (te or tr) else nxt
        if t >= 200 and t % 4 == 0:
            i = rng.integers(0, n, 32)
            o, nx = torch.as_tensor(obs_buf[i]), torch.as_tensor(next_buf[i])
            with torch.no_grad():
                y = double_dqn_targets(
                    torch.as_tensor(rew_buf[i]), torch.as_tensor(term_buf[i]), torch.full((32,), 0.99), q(nx), q_t(nx)
                )
            qa = q(o).gather(1, torch.as_tensor(act_buf[i]).unsqueeze(1)).squeeze(1)
            loss = F.huber_loss(qa, y)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(q.parameters(), 10.0)
            opt.step()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    env.close()
    return steps / wall, steps / cpu


def seeklib_loop(env_id: str, steps: int, warmup: int, num_envs: int, seed: int = 0) -> tuple[float, float, int]:
    """``train_d3qn`` itself after ``warmup``: steps per wall second, per CPU second, and updates taken."""
    from seeklib.agents.d3qn import train_d3qn

    common = dict(
        num_envs=num_envs,
        buffer_size=max(20_000, 2 * (warmup + steps)),
        learning_starts=200,
        eps_decay_steps=1_000,
        eval_every=0,
        eval_episodes=0,
        progress=False,
        seed=seed,
    )
    out = train_d3qn(env_id, warmup, None, **common)
    agent = out["agent"]
    updates_before = agent.updates
    t0, c0 = time.perf_counter(), time.process_time()
    train_d3qn(env_id, steps, None, agent=agent, **common)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return steps / wall, steps / cpu, agent.updates - updates_before


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="PongNoFrameskip-v4")
    p.add_argument("--steps", type=int, default=4_000, help="timed agent steps per loop")
    p.add_argument("--warmup", type=int, default=1_000, help="agent steps before timing (buffer fill)")
    p.add_argument("--num_envs", type=int, default=4)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    print(
        f"torch {torch.__version__}, {args.threads} thread(s), env {args.env}, {args.steps} timed steps, "
        f"os.getloadavg()={os.getloadavg()[0]:.2f} (other load skews absolute numbers, not who wins)"
    )
    from seeklib.agents.d3qn import update_timings

    ut = update_timings()
    print("update time per batch of 32 (ms of CPU time):  " + ",  ".join(f"{k}: {v:.1f}" for k, v in ut.items()))
    plain, plain_cpu = plain_fp32_loop(args.env, args.steps, args.warmup)
    ours, ours_cpu, updates = seeklib_loop(args.env, args.steps, args.warmup, args.num_envs)
    print(
        f"whole training loop, agent steps per wall second:  plain fp32 DQN loop {plain:.1f}  |  seeklib "
        f"train_d3qn {ours:.1f}  ({updates} updates)  ->  {ours / plain:.2f}x"
    )
    print(
        f"whole training loop, agent steps per CPU second:   plain fp32 DQN loop {plain_cpu:.1f}  |  seeklib "
        f"train_d3qn {ours_cpu:.1f}  ->  {ours_cpu / plain_cpu:.2f}x  (CPU time: robust to other load)"
    )


if __name__ == "__main__":
    main()
