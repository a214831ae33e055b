"""What lesson 09 (the CPU-speed appendix) measures: the CPU's bf16 flags, a 256 x 256 product and Adam's step in
each set-up, a stack of seeds against single seeds, and the wording of lesson 08's bf16 verdict and of the
committed benchmarks (``benchmarks/results/``). Timings are medians of ``repeats`` in ms of processor time (on one
thread: ``torch.set_num_threads(1)``), so other work on the machine slows them little.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[2]


def cpu_flags() -> set[str]:
    """The feature flags of the first processor in ``/proc/cpuinfo`` (empty where there is none)."""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def cpu_model() -> str:
    """The processor's model name, as ``/proc/cpuinfo`` gives it ("unknown CPU" elsewhere)."""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def _median_ms(fn, repeats: int) -> float:
    fn()  # warm-up: first calls allocate and pick kernels
    times = []
    for _ in range(repeats):
        t = time.process_time()  # processor time: what the work costs, whatever else runs on the machine
        fn()
        times.append(time.process_time() - t)
    return 1e3 * statistics.median(times)


def matmul_timing(repeats: int = 20, n: int = 256, seed: int = 0) -> dict[str, float]:
    """A batch of ``n`` rows times an ``n x n`` weight (a TD3 hidden layer), in fp32 and under bf16 autocast:
    ``fp32_ms``, ``bf16_ms`` (medians of ``repeats`` products of 10) and ``bf16_rel_error``, the relative
    Frobenius error of the bf16 product against fp32."""
    gen = torch.Generator().manual_seed(seed)
    x, w = torch.randn(n, n, generator=gen), torch.randn(n, n, generator=gen)

    def fp32():
        for _ in range(10):
            x @ w

    def bf16():
        with torch.autocast("cpu", torch.bfloat16):
            for _ in range(10):
                x @ w

    with torch.autocast("cpu", torch.bfloat16):
        low = (x @ w).float()
    exact = x @ w
    return {"fp32_ms": _median_ms(fp32, repeats) / 10, "bf16_ms": _median_ms(bf16, repeats) / 10,
            "bf16_rel_error": float((low - exact).norm() / exact.norm())}  # fmt: skip


def adam_timing(repeats: int = 20, hidden: int = 256, seed: int = 0) -> dict[str, float]:
    """One Adam step on a TD3 critic's parameters (two MLPs, obs 17 + act 6 -> hidden -> hidden -> 1), with its
    gradients set once: ms per step for ``for-loop`` (one tensor at a time), ``foreach`` (PyTorch's default on
    CPU) and ``fused`` (one kernel, ``TD3Config.fused_adam``)."""
    torch.manual_seed(seed)
    out = {}
    for name, options in (("for-loop", {"foreach": False}), ("foreach", {"foreach": True}), ("fused", {"fused": True})):
        nets = [torch.nn.Sequential(torch.nn.Linear(23, hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, hidden),
                                    torch.nn.ReLU(), torch.nn.Linear(hidden, 1)) for _ in range(2)]  # fmt: skip
        params = [p for net in nets for p in net.parameters()]
        for p in params:
            p.grad = torch.randn_like(p)
        opt = torch.optim.Adam(params, lr=3e-4, **options)
        out[name] = _median_ms(opt.step, repeats)
    return out


def _stack_agents(k: int, hidden=(256, 256), batch_size: int = 256):
    import gymnasium as gym

    from seeklib.agents.td3 import TD3Agent, TD3Config

    env = gym.make("Pendulum-v1")
    cfg = TD3Config(batch_size=batch_size, learning_starts=0, buffer_size=1_000, hidden=hidden)
    agents = []
    for seed in range(k):
        agent = TD3Agent(env.observation_space, env.action_space, cfg, device="cpu", seed=seed)
        rng = np.random.default_rng(seed)
        for _ in range(batch_size):
            s, s2 = rng.normal(size=3).astype(np.float32), rng.normal(size=3).astype(np.float32)
            agent.observe(s, rng.uniform(-2, 2, 1), rng.normal(), s2, False, False)
        agents.append(agent)
    return agents


def stack_timing(k: int = 3, repeats: int = 5) -> dict[str, float]:
    """ms for ``k`` TD3 seeds' updates (256-256, batch 256, random buffers): ``alone``, one ``learn`` per seed one
    after another, against ``stacked``, one ``SeedStack.learn`` of all ``k``."""
    from seeklib.agents.seed_stack import SeedStack

    alone = _stack_agents(k)
    stacked = SeedStack(_stack_agents(k))
    batches = [a.buffer.sample(a.config.batch_size) for a in alone]

    def one_by_one():
        for a, b in zip(alone, batches):
            a.learn(b)

    return {"alone": _median_ms(one_by_one, repeats),
            "stacked": _median_ms(lambda: stacked.learn(batches, list(range(k))), repeats)}  # fmt: skip


def plot_timings(axes, matmul: dict, adam: dict, stack: dict, title: str = "") -> None:
    """Three bar panels: the 256 x 256 product in fp32 and bf16, Adam's step by implementation, K seeds alone
    against stacked (ms, one thread)."""
    panels = (("256 × 256 product", {"fp32": matmul["fp32_ms"], "bf16 autocast": matmul["bf16_ms"]}),
              ("Adam step, TD3's critics", adam), (f"{len(stack) and 3} TD3 updates", stack))  # fmt: skip
    for ax, (name, values) in zip(axes, panels):
        ax.bar(list(values), list(values.values()), color=["tab:blue", "tab:orange", "tab:green"][: len(values)])
        ax.set(title=name, ylabel="ms (median)")
        ax.tick_params(axis="x", labelsize=8)
    if title:
        axes[0].figure.suptitle(title, fontsize=9)
    axes[0].figure.tight_layout()


def committed_png(name: str) -> Path:
    """The report profile's committed PNG of figure ``name``."""
    from seeklib.course.store import figures_dir

    return figures_dir("report") / f"{name}.png"


def bf16_verdict_text(metrics: dict) -> str:
    """Lesson 08's bf16 verdict on Hopper from its report results' ``metrics`` (``bf16_*``), as sentences; says
    so where those runs are not in the results."""
    bf16, fp32 = metrics.get("bf16_final_per_seed"), metrics.get("fp32_final_per_seed_at_bf16_steps")
    if not bf16 or not fp32:
        return "Not measured: lesson 08's report results hold no bf16 runs (they need a CPU with native bf16)."
    rank = metrics.get("bf16_rank_test") or {}
    step = metrics.get("bf16_compared_at_step", 0)
    text = (f"Hopper-v5 at step {step:,}: bf16 seeds {', '.join(f'{v:,.0f}' for v in bf16)}; fp32 seeds "
            f"{', '.join(f'{v:,.0f}' for v in fp32)} (native bf16 on that CPU: {metrics.get('bf16_native')}). "
            )  # fmt: skip
    if metrics.get("bf16_within_fp32_spread"):
        return text + "The bf16 mean lies within the fp32 seeds' spread: no cost to learning measured."
    text += "The bf16 mean lies outside the fp32 seeds' spread"
    if rank:
        text += (f"; bf16 ends higher in {rank['u']:.0f} of {rank['pairs']} (bf16, fp32) pairs of seeds, exact rank "
                 f"test p = {rank['p_value']:.2f}")  # fmt: skip
        if rank["u"] in (0, rank["pairs"]):
            text += (", the smallest 3 against 3 seeds can give: an ordering of the seeds, not a difference shown "
                     "at 5 %")  # fmt: skip
    return text + ". So TD3's default stays precision='fp32' until more seeds say otherwise."


def d3qn_precision_text(metrics: dict) -> str:
    """Lesson 07's D3QN on MinAtar Breakout, the full recipe in bf16 autocast against fp32 (its report results'
    ``precision``: the verdict, then each seed's final return), as sentences; says so where it is not there yet."""
    record = metrics.get("precision") or {}
    if not record.get("verdict"):
        return ("Not measured yet: lesson 07's report results hold no MinAtar precision comparison (its runs train "
                "in the report queue).")  # fmt: skip
    finals = "; ".join(f"{variant}: {', '.join(f'{x:.1f}' for x in rows['final'].values())}"
                       for variant, rows in record.get("per_seed", {}).items())  # fmt: skip
    partial = "" if record.get("complete") else " Not every run is done: a partial comparison."
    return f"{record['verdict']} Final return per seed ({record.get('score', 'final')}) -- {finals}.{partial}"


def bench_summary(name: str, lines: int = 12) -> str:
    """The first ``lines`` lines of ``benchmarks/results/<name>`` (its newest run: header and results)."""
    path = REPO / "benchmarks" / "results" / name
    if not path.exists():
        return f"(no {path.name} in this checkout)"
    return "\n".join(path.read_text().splitlines()[:lines])
