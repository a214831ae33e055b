"""What a checkpoint of a long run writes: the whole replay buffer against the transitions added since the last one.

    OMP_NUM_THREADS=1 python benchmarks/bench_checkpoint.py [--obs_dim 348] [--act_dim 17] [--filled 100000 300000]
        [--every 5000] [--dir /tmp]

For a buffer of ``--obs_dim`` observations (348: Humanoid-v5) filled to each ``--filled`` size, it times
``save_checkpoint`` of the buffer's ``state_dict()`` (what every checkpoint wrote before replay chains) and of its
``delta_state_dict`` after ``--every`` more adds (what ``seeklib.train`` writes now between two whole copies), and
prints megabytes and seconds of each, the time measured with the file flushed to disk. The numbers depend on the
disk; compare the rows of one run.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from seeklib.buffers import ReplayBuffer
from seeklib.checkpoint import save_checkpoint


def fill(buf: ReplayBuffer, n: int, obs_dim: int, act_dim: int, rng: np.random.Generator) -> None:
    obs = rng.standard_normal((n, obs_dim)).astype(np.float32)
    for i in range(n):
        buf.add(obs[i], np.zeros(act_dim, np.float32), 0.0, obs[i], False, False)


def timed_save(path: Path, state: dict) -> tuple[float, float]:
    start = time.perf_counter()
    save_checkpoint(path, state)  # flushed with fsync before the rename
    seconds = time.perf_counter() - start
    megabytes = path.stat().st_size / 1e6
    path.unlink()
    return megabytes, seconds


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--obs_dim", type=int, default=348)
    parser.add_argument("--act_dim", type=int, default=17)
    parser.add_argument("--filled", type=int, nargs="+", default=[100_000, 300_000])
    parser.add_argument("--every", type=int, default=5_000)
    parser.add_argument("--dir", default=tempfile.gettempdir())
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    obs_space = gym.spaces.Box(-np.inf, np.inf, (args.obs_dim,), np.float32)
    act_space = gym.spaces.Box(-1.0, 1.0, (args.act_dim,), np.float32)
    print(f"obs_dim {args.obs_dim}, act_dim {args.act_dim}, a checkpoint every {args.every:,} steps, in {args.dir}")
    for filled in args.filled:
        buf = ReplayBuffer(filled + args.every, obs_space, act_space, seed=0)
        fill(buf, filled, args.obs_dim, args.act_dim, rng)
        since = buf.added
        fill(buf, args.every, args.obs_dim, args.act_dim, rng)
        path = Path(args.dir) / "bench_checkpoint_replay.pt"
        whole_mb, whole_s = timed_save(path, buf.state_dict())
        delta_mb, delta_s = timed_save(path, buf.delta_state_dict(since))
        ratio = whole_s / max(delta_s, 1e-9)
        print(f"  {buf.size:>9,} transitions: whole buffer {whole_mb:8.1f} MB in {whole_s:6.2f} s; "
              f"the last {args.every:,} {delta_mb:6.1f} MB in {delta_s:5.2f} s ({ratio:.0f}x less time)")  # fmt: skip


if __name__ == "__main__":
    main()
