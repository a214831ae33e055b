"""The seed's command line: ``python -m seeklib.run --env_name BreakoutNoFrameskip-v4``.

Discrete action spaces default to D3QN on ALE and MinAtar games (MinAtar with ``seeklib.train_atari.MINATAR_RECIPE``
under ``--set``), to DQN on other discrete ones, continuous ones to TD3, ``seeklib/SourceSeeking-v0`` to DDPG.
A run directory (default ``$SEEKLIB_RUN_ROOT/<env>__<algo>__<seed>``, the root ``runs/`` unless set) receives
config.json, provenance.json, progress.csv, eval.csv and checkpoint.pt; ``--resume`` continues from its
checkpoint and refuses a run whose config differs. ``--seeds 0 1 2`` (TD3, DDPG) trains several seeds in one
process with their updates stacked (``seeklib.agents.seed_stack``), one ordinary run directory per seed.
SIGTERM or SIGINT write a last checkpoint and stop (exit status 128 + signal). Bad names or values end with one
line that lists what is valid, and exit status 2.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

import gymnasium as gym


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one clear line, exit status 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def default_algo(env_id: str, env: gym.Env) -> str:
    from seeklib.envs import SOURCE_SEEKING_ID, is_atari, is_minatar

    if env_id.rsplit(":", 1)[-1] == SOURCE_SEEKING_ID:  # also "module:seeklib/SourceSeeking-v0"
        return "ddpg"
    if isinstance(env.action_space, gym.spaces.Discrete):
        # D3QN's networks are the seed's Atari convolutions (MinAtar: Young & Tian's); vector observations get DQN
        return "d3qn" if is_atari(env_id) or is_minatar(env_id) else "dqn"
    return "td3"


def parse_overrides(items: list[str]) -> dict:
    """``["lr=3e-4", "hidden=(64, 64)"]`` -> ``{"lr": 3e-4, "hidden": (64, 64)}`` (Python literals)."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--set expects KEY=VALUE, got {item!r}")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key] = value  # a bare string such as replay=prioritized
    return out


def build_parser() -> argparse.ArgumentParser:
    from seeklib.agents import ALGOS
    from seeklib.device import DEVICES

    p = _Parser(prog="python -m seeklib.run", description=__doc__.splitlines()[0])
    p.add_argument("--env_name", required=True, help="gymnasium id, e.g. PongNoFrameskip-v4, Hopper-v5")
    p.add_argument("--algo", choices=list(ALGOS), default=None, help="default: by action space")
    p.add_argument("--total_steps", type=int, default=None, help="environment steps (default: the agent's)")
    p.add_argument("--seed", type=int, default=None, help="default 0")
    stacked = "TD3/DDPG: train these seeds in one process, updates stacked (a run directory each)"
    p.add_argument("--seeds", type=int, nargs="+", default=None, metavar="S", help=stacked)
    p.add_argument("--run_dir", default=None, help="default $SEEKLIB_RUN_ROOT/<env>__<algo>__<seed> (root: runs/)")
    p.add_argument("--resume", action="store_true", help="continue from run_dir/checkpoint.pt")
    p.add_argument("--device", default="auto", choices=list(DEVICES))
    every = "steps between evaluations (default 5,000 as seed 004; D3QN on Atari: 50,000)"
    p.add_argument("--eval_every", type=int, default=None, help=every)
    p.add_argument("--eval_episodes", type=int, default=10, help="noise-free episodes per evaluation")
    p.add_argument("--checkpoint_every", type=int, default=None, help="steps between checkpoints (default: the loop's)")
    eps = "D3QN on Atari: random-action rate in evaluation (0 = greedy; 0.001 stops a greedy policy looping)"
    p.add_argument("--eval_epsilon", type=float, default=0.001, help=eps)
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="agent config overrides")
    env_kwargs = "environment arguments, e.g. obs_mode=image reward=eq17"
    p.add_argument("--env_kwargs", nargs="*", default=[], metavar="KEY=VALUE", help=env_kwargs)
    p.add_argument("--no_progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    import seeklib  # noqa: F401  (registers the environments)
    from seeklib.agents import make_agent
    from seeklib.envs import check_env_id, is_atari, is_minatar, make_env
    from seeklib.train import train

    try:
        check_env_id(args.env_name)
        overrides = parse_overrides(args.set)
        env_kwargs = parse_overrides(args.env_kwargs)
    except ValueError as err:
        parser.error(str(err))
    for flag, least in (("total_steps", 1), ("checkpoint_every", 1), ("eval_every", 0), ("eval_episodes", 0)):
        value = getattr(args, flag)
        if value is not None and value < least:
            what = "a positive whole number" if least else "0 (no periodic evaluation) or a positive whole number"
            parser.error(f"--{flag} must be {what}, got {value}")
    if args.seed is not None and args.seeds is not None:
        parser.error("give --seed (one run) or --seeds (several stacked), not both")
    args.seed = 0 if args.seed is None else args.seed
    try:
        probe = make_env(args.env_name, train=True, **env_kwargs)
    except (ValueError, TypeError) as err:
        parser.error(f"bad --env_kwargs for {args.env_name}: {err}")
    algo = args.algo or default_algo(args.env_name, probe)
    if algo == "d3qn" and env_kwargs:  # its games are built by the vectorised loop (train_atari.d3qn_games)
        parser.error(f"--env_kwargs does not reach d3qn's vectorised games; got {sorted(env_kwargs)}")
    from seeklib.runs import ConfigMismatchError, run_root

    if algo == "d3qn" and is_minatar(args.env_name):  # the Atari defaults do not fit MinAtar's small games
        from seeklib.train_atari import MINATAR_RECIPE

        overrides = {**MINATAR_RECIPE, **overrides}
    seeds = args.seeds or [args.seed]
    if args.seeds is not None:
        if algo not in ("td3", "ddpg"):
            parser.error(f"--seeds stacks TD3 and DDPG only, not {algo}; train one --seed per run")
        if args.run_dir is not None:
            parser.error("--run_dir names one run; with --seeds each seed gets $SEEKLIB_RUN_ROOT/<env>__<algo>__<seed>")
        if len(set(seeds)) != len(seeds):
            parser.error(f"--seeds must differ, got {seeds}")
    run_dirs = [Path(args.run_dir or run_root() / f"{args.env_name.replace('/', '_')}__{algo}__{s}") for s in seeds]
    for run_dir in run_dirs:  # --resume on a directory with no checkpoint yet starts there afresh, and says so
        resuming = (" (resuming)" if (run_dir / "checkpoint.pt").exists() else
                    " (--resume: no checkpoint there yet; starting a fresh run)") if args.resume else ""  # fmt: skip
        print(f"run directory: {run_dir.resolve()}{resuming}", flush=True)
    try:
        agents = [
            make_agent(algo, probe.observation_space, probe.action_space, device=args.device, seed=s, **overrides)
            for s in seeds
        ]
        if args.seeds is not None:
            from seeklib.agents.seed_stack import SeedStack

            SeedStack.check(agents)
    except (ValueError, TypeError) as err:
        parser.error(str(err))
    agent, run_dir = agents[0], run_dirs[0]
    probe.close()
    total_steps = args.total_steps or getattr(agent.config, "total_steps", None) or 1_000_000
    if algo == "d3qn":  # vectorised ALE loop of its own (several games stepped together in C++)
        from seeklib.train_atari import train_d3qn

        if not (is_atari(args.env_name) or is_minatar(args.env_name)):
            parser.error(f"d3qn trains on ALE and MinAtar games only, got {args.env_name!r}; use --algo dqn for it")
        if not 0.0 <= args.eval_epsilon <= 1.0:
            parser.error(f"--eval_epsilon must be in [0, 1], got {args.eval_epsilon}")
        try:
            result = train_d3qn(
                args.env_name,
                total_steps,
                run_dir,
                seed=args.seed,
                config=agent.config,
                device=args.device,
                eval_every=50_000 if args.eval_every is None else args.eval_every,
                eval_episodes=args.eval_episodes,
                eval_epsilon=args.eval_epsilon,
                checkpoint_every=args.checkpoint_every,
                resume=args.resume,
                progress=not args.no_progress,
            )
        except ConfigMismatchError as err:
            parser.error(str(err))
    else:
        from seeklib.runs import RunDir
        from seeklib.train import train_stacked

        every = 5_000 if args.eval_every is None else args.eval_every  # 0: no periodic evaluation
        common = dict(eval_every=every, eval_episodes=args.eval_episodes, resume=args.resume,
                      progress=not args.no_progress)  # fmt: skip
        stores = [RunDir(d, config={"env_name": args.env_name, "env_kwargs": env_kwargs},
                         checkpoint_every=args.checkpoint_every) for d in run_dirs]  # fmt: skip
        make = lambda train: make_env(args.env_name, train=train, **env_kwargs)  # noqa: E731
        try:
            if args.seeds is None:
                results = [train(agent, make, total_steps, stores[0], seed=args.seed, **common)]
            else:
                results = train_stacked(agents, make, total_steps, stores, **common)
        except ConfigMismatchError as err:
            parser.error(str(err))
        result = results[0]
    for s, r, d in zip(seeds, results if algo != "d3qn" else [result], run_dirs):
        ev = r.get("last_eval") or {}
        print(
            f"{algo} on {args.env_name}, seed {s}: {r['step']} steps, {r['episodes']} episodes, "
            f"eval return {ev.get('eval_return_mean', float('nan')):.2f} -> {d}"
        )
    if result.get("stopped"):  # stopped by SIGTERM / SIGINT after its last checkpoint
        return 128 + int(result.get("signum") or 15)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # the loop wrote its checkpoint first
        sys.exit(130)
