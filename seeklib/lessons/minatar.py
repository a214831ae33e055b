"""Lesson 07 on MinAtar: the same D3QN learning MinAtar Breakout in minutes, its ablation, and bf16 against fp32.

MinAtar (Young & Tian 2019; ``seeklib.envs.minatar``) keeps what makes Atari hard for a value method -- delayed
rewards, a moving ball, a policy read off pixels -- on a 10 x 10 grid, so an update costs ~2.5 ms instead of
~35 ms and a run that learns takes minutes on one core. Every run here is ``seeklib.train_atari.train_d3qn`` (the
Atari loop, agent and update: ``seeklib.agents.d3qn``) through ``seeklib.course.grid.run_grid``: cached,
resumable, local or Ray.

* ``tutorial_spec(mb)``: the tutorial's one run (``mb = budget("07_d3qn_atari", profile)["minatar"]``).
* ``ablation_specs(mb)``: the full recipe, each ingredient removed in turn (``seeklib.lessons.atari.ABLATIONS``)
  and plain DQN (all four removed), per game and seed; ``precision_specs(mb)``: the full recipe in fp32 (the same
  runs as the ablation's) and in bf16 autocast; ``all_specs(mb)``: both, each run once (for a queue script).
* ``run_minatar(specs, profile)``: train them into ``<run root>/07_d3qn_atari/<profile>/``.
* ``score_matrix`` -> ``interval_table`` (IQM and mean over seeds with rliable's stratified-bootstrap 95 %
  intervals) and ``improvement_table`` (rliable's probability of improvement of the full recipe over each
  variant, with its interval); ``verdicts`` words them; ``curves_figure`` / ``ablation_figure`` draw them.

A run's score is the mean of its last ``LAST_EVALS`` evaluations at or before the budget (each ``eval_episodes``
games at ``EVAL_EPSILON``), and its "mean over training" the mean of all of them (the normalised area under
its learning curve): the first says where a run ended, the second how early it learned.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from seeklib.course.grid import RunSpec
from seeklib.lessons.atari import ABLATIONS, training_seconds
from seeklib.train_atari import MINATAR_RECIPE

NOTEBOOK = "07_d3qn_atari"
EVAL_EPSILON = 0.001  # as on Atari (train_d3qn's default); MinAtar's sticky actions (p = 0.1) also act in evaluation
LAST_EVALS = 3  # a run's final score: the mean of its last 3 evaluations

INGREDIENTS = ("no_double", "no_dueling", "no_per", "n_step_1")  # each removes one of D3QN's four ingredients
# "d3qn": the full recipe; one ingredient removed in turn; "dqn": all four removed (Mnih et al.'s DQN with Adam)
VARIANTS: dict[str, dict[str, Any]] = {
    "d3qn": dict(ABLATIONS["d3qn"]),
    **{name: dict(ABLATIONS[name]) for name in INGREDIENTS},
    "dqn": {key: value for name in INGREDIENTS for key, value in ABLATIONS[name].items()},
}
WHAT_IS_REMOVED = {"no_double": "double Q-learning", "no_dueling": "the dueling head", "no_per": "prioritized replay",
                   "n_step_1": "3-step returns", "dqn": "all four ingredients (plain DQN)"}  # fmt: skip
BF16 = "d3qn_bf16"  # the full recipe in bf16 autocast; its fp32 twin is the ablation's "d3qn"


def run_name(env_id: str, variant: str) -> str:
    """``"MinAtar-Breakout-v1__no_per"``: a RunSpec's ``name`` (its run directory adds ``__seed<k>``)."""
    return f"{env_id.replace('/', '-')}__{variant}"


def _spec(mb: dict, env_id: str, variant: str, overrides: dict, seed: int, steps: int, evals: dict) -> RunSpec:
    return RunSpec(name=run_name(env_id, variant), algo="d3qn", env_id=env_id, seed=int(seed), total_steps=int(steps),
                   overrides={**MINATAR_RECIPE, **mb.get("agent", {}), **overrides}, eval_every=evals["eval_every"],
                   eval_episodes=evals["eval_episodes"], device="cpu",
                   loop_kwargs={"eval_max_steps": mb["eval_max_steps"], "eval_epsilon": EVAL_EPSILON})  # fmt: skip


def tutorial_spec(mb: dict) -> RunSpec:
    """The tutorial's run: the full recipe on ``mb["tutorial"]["game"]`` for its ``steps``, one seed."""
    tut = mb["tutorial"]
    return _spec(mb, tut["game"], "d3qn", {}, tut["seed"], tut["steps"], tut)


def ablation_specs(mb: dict) -> list[RunSpec]:
    """One RunSpec per game, variant (``mb["ablation"]["variants"]``, names of ``VARIANTS``) and seed."""
    ab = mb["ablation"]
    unknown = [v for v in ab["variants"] if v not in VARIANTS]
    if unknown:
        raise ValueError(f"unknown MinAtar ablation variant(s) {unknown}; valid: {', '.join(VARIANTS)}")
    return [_spec(mb, game, variant, VARIANTS[variant], seed, ab["steps"], ab)
            for game in ab["games"] for variant in ab["variants"] for seed in ab["seeds"]]  # fmt: skip


def precision_specs(mb: dict) -> list[RunSpec]:
    """The full recipe in fp32 (the ablation's own ``d3qn`` runs: the same specs, trained once) and in bf16
    autocast (``precision="bf16"``), at the ablation's budget, on ``mb["precision"]["games"]`` and ``["seeds"]``."""
    ab, pr = mb["ablation"], mb["precision"]
    return [_spec(mb, game, name, over, seed, ab["steps"], ab) for game in pr["games"] for seed in pr["seeds"]
            for name, over in (("d3qn", {}), (BF16, {"precision": "bf16"}))]  # fmt: skip


def all_specs(mb: dict) -> list[RunSpec]:
    """The ablation's and the precision comparison's runs, each once (what a queue script trains)."""
    seen: dict[str, RunSpec] = {}
    for spec in ablation_specs(mb) + precision_specs(mb):
        seen.setdefault(spec.run_name, spec)
    return list(seen.values())


def run_minatar(specs: list[RunSpec], profile: str, workers: int = 1, until: int | None = None) -> dict[str, list]:
    """Train ``specs`` (those not finished) under ``<run root>/07_d3qn_atari/<profile>/``; ``{name: [run dirs]}``."""
    from seeklib.course.grid import run_grid
    from seeklib.course.store import lesson_runs

    return run_grid(specs, lesson_runs(NOTEBOOK, profile), workers=workers, until=until)


def run_dirs(specs: Iterable[RunSpec], profile: str) -> dict[str, list[Path]]:
    """``{name: [run dir per seed]}`` of ``specs`` without training anything (what exists is read, the rest is
    missing)."""
    from seeklib.course.store import lesson_runs

    root = lesson_runs(NOTEBOOK, profile)
    out: dict[str, list[Path]] = {}
    for spec in specs:
        out.setdefault(spec.name, []).append(root / spec.run_name)
    return out


# ---------------------------------------------------------------------------------------------- scores
def run_scores(run_dir: str | Path, at_step: int | None = None, last: int = LAST_EVALS) -> dict[str, Any] | None:
    """``{"seed", "step", "final", "mean"}`` of one run from its ``eval.csv`` (evaluations at or before ``at_step``):
    ``final`` the mean of its last ``last`` evaluations, ``mean`` the mean of all; ``None`` with no evaluation."""
    path = Path(run_dir) / "eval.csv"
    if not path.exists() or not path.stat().st_size:
        return None
    ev = pd.read_csv(path).dropna(subset=["eval_return_mean"])
    if at_step is not None:
        ev = ev[ev["step"] <= at_step]
    if ev.empty:
        return None
    name = Path(run_dir).name
    seed = int(name.rsplit("seed", 1)[-1]) if "__seed" in name else -1
    values = ev["eval_return_mean"].to_numpy(float)
    return {"seed": seed, "step": int(ev["step"].iloc[-1]), "final": float(values[-last:].mean()),
            "mean": float(values.mean())}  # fmt: skip


def seed_table(runs: dict[str, list[Path]], steps: int) -> pd.DataFrame:
    """One row per run of ``runs`` (``{name: [run dirs]}``): ``name``, ``game``, ``variant``, ``seed``, ``step`` (its
    last evaluation at or before ``steps``), ``final``, ``mean`` and ``done`` (evaluated at ``steps``)."""
    rows = []
    for name, dirs in runs.items():
        game, variant = name.rsplit("__", 1)
        for d in dirs:
            s = run_scores(d, at_step=steps)
            if s is not None:
                rows.append({"name": name, "game": game, "variant": variant, **s, "done": s["step"] >= steps})
    return pd.DataFrame(rows, columns=["name", "game", "variant", "seed", "step", "final", "mean", "done"])


def score_matrix(table: pd.DataFrame, measure: str = "final") -> dict[str, np.ndarray]:
    """``{variant: scores (n_seeds, n_games)}`` of the runs of ``seed_table`` that reached the budget (``done``), for
    rliable; a variant is kept only where every game has the same number of finished seeds (else it is still
    training and left out)."""
    out = {}
    done = table[table["done"]]
    games = sorted(table["game"].unique())
    for variant, rows in done.groupby("variant", sort=False):
        cols = [rows[rows["game"] == g].sort_values("seed")[measure].to_numpy(float) for g in games]
        if cols and all(len(c) == len(cols[0]) and len(c) for c in cols):
            out[variant] = np.stack(cols, axis=1)
    return out


@contextlib.contextmanager
def _rliable_quietly():
    """rliable 1.2 passes ``random_state`` to arch 7, which warns (FutureWarning) at every call: not the reader's."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
        yield


def interval_table(scores: dict[str, np.ndarray], games: Sequence[str] | None = None, reps: int = 20_000,
                   seed: int = 0) -> pd.DataFrame:  # fmt: skip
    """Per variant and game (column ``g`` of the matrices, named ``games[g]``): the IQM and the mean over seeds, each
    with rliable's 95 % stratified-bootstrap interval (``iqm``, ``iqm_low``, ``iqm_high``, ``mean``, ``mean_low``,
    ``mean_high``), ``seeds`` and ``per_seed``.

    With 5 seeds the IQM is the mean of the middle 2.5 values (rliable: the scipy ``trim_mean`` at 25 %), robust to
    one seed that failed or flew; with 2-3 seeds the bootstrap interval is about their range.
    """
    from rliable import library as rly
    from rliable import metrics

    rows = []
    for variant, m in scores.items():
        for g in range(m.shape[1]):
            col = m[:, g : g + 1]
            with _rliable_quietly():
                points, intervals = rly.get_interval_estimates(
                    {variant: col}, lambda x: np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)]),
                    reps=reps, random_state=np.random.RandomState(seed))  # fmt: skip
            (iqm, mean), ((iqm_lo, mean_lo), (iqm_hi, mean_hi)) = points[variant], intervals[variant]
            game = games[g] if games is not None else g
            rows.append({"variant": variant, "game": game, "seeds": int(col.shape[0]), "iqm": float(iqm),
                         "iqm_low": float(iqm_lo), "iqm_high": float(iqm_hi), "mean": float(mean),
                         "mean_low": float(mean_lo), "mean_high": float(mean_hi),
                         "per_seed": [round(float(v), 2) for v in col[:, 0]]})  # fmt: skip
    return pd.DataFrame(rows)


def improvement_table(scores: dict[str, np.ndarray], reference: str = "d3qn", reps: int = 20_000,
                      seed: int = 0) -> pd.DataFrame:  # fmt: skip
    """rliable's probability of improvement P(reference > variant) for every other variant, averaged over games
    (a run of one against a run of the other: ties count one half), with its 95 % stratified-bootstrap interval
    (``poi``, ``poi_low``, ``poi_high``), and the exact two-sided rank test of the seeds (``p_value``,
    ``seeklib.course.stats.rank_test``; one game only, else NaN). 0.5 means neither is ahead."""
    from rliable import library as rly
    from rliable import metrics

    from seeklib.course.stats import rank_test

    if reference not in scores:
        return pd.DataFrame(columns=["variant", "poi", "poi_low", "poi_high", "p_value"])
    rows = []
    for variant, m in scores.items():
        if variant == reference:
            continue
        pair = {f"{reference},{variant}": [scores[reference], m]}
        with _rliable_quietly():
            points, intervals = rly.get_interval_estimates(pair, metrics.probability_of_improvement, reps=reps,
                                                           random_state=np.random.RandomState(seed))  # fmt: skip
        (poi,), ((lo,), (hi,)) = np.atleast_1d(points[f"{reference},{variant}"]), intervals[f"{reference},{variant}"]
        p = rank_test(scores[reference][:, 0], m[:, 0])["p_value"] if m.shape[1] == 1 else float("nan")
        rows.append({"variant": variant, "poi": float(poi), "poi_low": float(lo), "poi_high": float(hi), "p_value": p})
    return pd.DataFrame(rows)


def verdicts(intervals: pd.DataFrame, improvements: pd.DataFrame, steps: int, reference: str = "d3qn",
             measure: str = "final return") -> list[str]:  # fmt: skip
    """One sentence per variant of ``improvement_table``: its IQM against the reference's, and what the probability
    of improvement's interval allows one to say -- the reference better (interval above 0.5), the variant better
    (below 0.5), or not shown apart at this many seeds (0.5 inside it)."""
    from seeklib.course.stats import format_interval, p_text

    def iqm(variant: str) -> str:
        rows = intervals[intervals["variant"] == variant]
        return ", ".join(format_interval(r.iqm, r.iqm_low, r.iqm_high) for r in rows.itertuples())

    ref_seeds = int(intervals[intervals["variant"] == reference]["seeds"].min())
    lines = []
    for r in improvements.itertuples():
        n = int(intervals[intervals["variant"] == r.variant]["seeds"].min())
        what = WHAT_IS_REMOVED.get(r.variant, r.variant)
        poi = f"P(full recipe > {r.variant}) = {r.poi:.2f} [{r.poi_low:.2f}, {r.poi_high:.2f}]"
        if np.isfinite(r.p_value):
            poi += f", exact rank test p = {p_text(r.p_value)}"
        if min(n, ref_seeds) < 2:  # one run against one: a bootstrap of one value has no spread to judge by
            say = "not judged: one seed on a side has no spread to compare against"
        elif r.poi_low > 0.5:
            say = (f"{what} helps: the full recipe is ahead beyond the bootstrap's noise" if r.variant != BF16 else
                   "bf16 autocast costs return: fp32 is ahead beyond the bootstrap's noise")  # fmt: skip
        elif r.poi_high < 0.5:
            say = (f"{what} hurts here: the variant without it is ahead beyond the bootstrap's noise"
                   if r.variant != BF16 else "bf16 autocast is ahead beyond the bootstrap's noise")  # fmt: skip
        else:
            say = f"not shown apart at {n} against {ref_seeds} seeds (0.5 lies inside the interval)"
        lines.append(f"{r.variant} ({n} seed{'s' * (n != 1)}) at {steps:,} steps: IQM {measure} {iqm(r.variant)} "
                     f"against the full recipe's {iqm(reference)} ({ref_seeds} seed{'s' * (ref_seeds != 1)}); {poi}: "
                     f"{say}.")  # fmt: skip
    return lines


def tutorial_summary(run_dir: str | Path, random: float) -> dict[str, Any]:
    """What the tutorial's run reached: ``step`` and ``score`` of its last evaluation, ``best`` over evaluations,
    ``random`` (uniform random play's score), ``times_random`` (score / random) and ``seconds`` of training."""
    ev = pd.read_csv(Path(run_dir) / "eval.csv").dropna(subset=["eval_return_mean"])
    score = float(ev["eval_return_mean"].iloc[-1])
    seconds = training_seconds([run_dir])
    return {"step": int(ev["step"].iloc[-1]), "score": score, "best": float(ev["eval_return_mean"].max()),
            "random": float(random), "times_random": score / random if random > 0 else float("nan"),
            "seconds": seconds[0] if seconds else float("nan")}  # fmt: skip


def random_score(env_id: str, episodes: int = 100, max_steps: int = 27_000, seed: int = 1_000_000) -> dict[str, float]:
    """Uniform random play's score on ``env_id``, by the same evaluation code as the agents."""
    from seeklib.lessons.atari import UniformRandomPlayer
    from seeklib.train_atari import d3qn_games, evaluate_atari

    games = d3qn_games(env_id, 1, train=False)
    n_actions = int(games.single_action_space.n)
    games.close()
    return evaluate_atari(UniformRandomPlayer(n_actions, seed), env_id, episodes, seed=seed, max_steps=max_steps)


# ---------------------------------------------------------------------------------------------- figures
def curves_figure(runs: dict[str, list[Path]], steps: int, random: float | None = None,
                  variants: Sequence[str] | None = None):  # fmt: skip
    """Learning curves, one panel per game: the evaluation return of every variant of ``runs`` (``{name: [run
    dirs]}``), each seed thin, the mean over seeds thick with a 95 % bootstrap band (``plot_band``; the legend
    counts the seeds, "(n=5)"), uniform random play dashed."""
    import matplotlib.pyplot as plt

    from seeklib.course.plotting import plot_band, read_runs

    games = sorted({name.rsplit("__", 1)[0] for name in runs})
    fig, axes = plt.subplots(1, len(games), figsize=(6.2 * len(games), 4.0), squeeze=False)
    for ax, game in zip(axes[0], games):
        names = [n for n in runs if n.startswith(game + "__")]
        names = [n for v in (variants or VARIANTS) for n in names if n.endswith("__" + v)] or names
        for i, name in enumerate(names):
            frames = [f[f["step"] <= steps] for f in read_runs(runs[name])]
            plot_band(ax, frames, label=name.rsplit("__", 1)[1], color="k" if name.endswith("__d3qn") else f"C{i}",
                      lw=2.4 if name.endswith("__d3qn") else 1.6)  # fmt: skip
        if random is not None:
            ax.axhline(random, color="0.4", ls="--", lw=1, label=f"uniform random play ({random:.2f})")
        ax.set_title(game.replace("-", "/", 1), fontsize=10)
        ax.set_xlabel("agent steps")
        ax.set_ylabel(f"evaluation return (games at eps {EVAL_EPSILON})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig


def ablation_figure(intervals: pd.DataFrame, improvements: pd.DataFrame, steps: int, reference: str = "d3qn"):
    """Two panels: the IQM over seeds per variant with its 95 % stratified-bootstrap interval and a dot per seed
    (first game), and the probability that the full recipe beats each variant, with its interval and 0.5
    marked; every label counts its seeds."""
    import matplotlib.pyplot as plt

    first = intervals[intervals["game"] == intervals["game"].iloc[0]].reset_index(drop=True)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 0.5 * len(first) + 1.8))
    y = np.arange(len(first))
    labels = [f"{v} (n={n})" for v, n in zip(first["variant"], first["seeds"])]
    colors = ["k" if v == reference else "C1" for v in first["variant"]]
    ax1.barh(y, first["iqm"], color=colors, alpha=0.35)
    ax1.errorbar(first["iqm"], y, xerr=np.vstack([first["iqm"] - first["iqm_low"], first["iqm_high"] - first["iqm"]]),
                 fmt="none", color="k", capsize=3)  # fmt: skip
    for yi, per in zip(y, first["per_seed"]):
        ax1.plot(per, [yi] * len(per), "k.", ms=5)
    ax1.set_yticks(y, labels)
    ax1.invert_yaxis()
    ax1.set_xlabel(f"IQM of the final return at {steps // 1000}k steps (bar; whisker: 95 % stratified bootstrap; "
                   "dots: seeds)", fontsize=8)  # fmt: skip
    ax1.grid(axis="x", alpha=0.3)
    imp = improvements.reset_index(drop=True)
    n_of = dict(zip(first["variant"], first["seeds"]))
    y2 = np.arange(len(imp))
    ax2.errorbar(imp["poi"], y2, xerr=np.vstack([imp["poi"] - imp["poi_low"], imp["poi_high"] - imp["poi"]]),
                 fmt="o", color="C0", capsize=3)  # fmt: skip
    ax2.axvline(0.5, color="0.4", ls="--", lw=1)
    ax2.set_yticks(y2, [f"{reference} > {v} (n={n_of.get(v, '?')})" for v in imp["variant"]])
    ax2.invert_yaxis()
    ax2.set_xlim(0, 1)
    ax2.set_xlabel("probability of improvement of the full recipe (rliable; 95 % interval)", fontsize=8)
    ax2.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------------------------- what it says
# Obando-Ceron & Castro (2021), "Revisiting Rainbow" (arXiv:2011.14826), section 4: each component removed in turn from
# *Rainbow* (which also has distributional returns and noisy nets, and which this lesson does not run) on MinAtar's
# games, as this lesson reads them: one line each, written from the paper's text without its figures at hand, so
# check them against its MinAtar ablation figure before quoting them elsewhere. Their ablation starts from a
# different agent, so agreement or disagreement with it is a comparison of directions, not of sizes.
REVISITING_RAINBOW = {
    "no_double": "Revisiting Rainbow finds removing double Q-learning from Rainbow changes little on MinAtar",
    "no_dueling": "Revisiting Rainbow finds removing the dueling head from Rainbow changes little on MinAtar",
    "no_per": "Revisiting Rainbow finds prioritized replay's effect on MinAtar small and game-dependent",
    "n_step_1": "Revisiting Rainbow finds removing n-step returns among the largest losses on MinAtar, as Hessel et "
                "al. (2018) found on Atari",
    "dqn": "Revisiting Rainbow, like Hessel et al., finds Rainbow well ahead of plain DQN",
}  # fmt: skip


def unfinished(table: pd.DataFrame, specs: Sequence[RunSpec]) -> list[str]:
    """One line per run name of ``specs`` with a seed short of its budget: how many seeds are done and where the
    rest are (``seed_table`` rows; a seed with no evaluation yet counts as at step 0)."""
    lines = []
    for name in dict.fromkeys(s.name for s in specs):
        mine = [s for s in specs if s.name == name]
        rows = table[table["name"] == name]
        done = int(rows["done"].sum())
        if done < len(mine):
            at = {int(r.seed): int(r.step) for r in rows.itertuples()}
            where = ", ".join(f"seed {s.seed} at {at.get(s.seed, 0):,}" for s in mine
                              if at.get(s.seed, 0) < s.total_steps)  # fmt: skip
            lines.append(f"{name}: {done} of {len(mine)} seeds at {mine[0].total_steps:,} steps ({where}): not "
                         "judged until every seed is done.")  # fmt: skip
    return lines


def ingredient_verdicts(intervals: pd.DataFrame, improvements: pd.DataFrame, steps: int) -> dict[str, str]:
    """``{variant: sentence}``: ``verdicts``' sentence on each variant (IQM, probability of improvement and what its
    interval allows) followed by Revisiting Rainbow's finding on the same ingredient (``REVISITING_RAINBOW``)."""
    if not len(improvements):
        return {}
    lines = verdicts(intervals, improvements, steps)
    return {v: f"{line} {REVISITING_RAINBOW[v]}." if v in REVISITING_RAINBOW else line
            for v, line in zip(improvements["variant"], lines)}  # fmt: skip


def ablation_record(table: pd.DataFrame, intervals: pd.DataFrame, improvements: pd.DataFrame,
                    said: dict[str, str], steps: int, complete: bool) -> dict[str, Any]:  # fmt: skip
    """The ``minatar_ablation`` entry of lesson 07's results file: the budget, per-seed final and mean scores, the
    IQM / mean intervals and probabilities of improvement, the verdicts, and whether every run is done."""
    per_seed = {v: {"final": dict(zip(rows["seed"].astype(str), rows["final"].round(3))),
                    "mean": dict(zip(rows["seed"].astype(str), rows["mean"].round(3)))}
                for v, rows in table.groupby("variant", sort=False)}  # fmt: skip
    return {"steps": int(steps), "complete": bool(complete), "per_seed": per_seed,
            "intervals": intervals.to_dict(orient="records"), "improvement": improvements.to_dict(orient="records"),
            "verdicts": said, "score": f"mean of the last {LAST_EVALS} evaluations, {EVAL_EPSILON} exploration",
            "reference": "Obando-Ceron & Castro 2021, arXiv:2011.14826"}  # fmt: skip


def precision_text(intervals: pd.DataFrame, improvements: pd.DataFrame, steps: int) -> str:
    """bf16 autocast against fp32 on the full recipe, in words: both IQMs with their intervals, the probability
    that fp32 is ahead, and the choice it supports (bf16 only where it learns the same within the seeds' noise)."""
    if BF16 not in set(improvements.get("variant", [])):
        return "bf16 against fp32: not every run is done yet, so no comparison (the runs are listed above)."
    line = verdicts(intervals, improvements[improvements["variant"] == BF16], steps)[0]
    r = improvements[improvements["variant"] == BF16].iloc[0]
    if int(intervals[intervals["variant"].isin([BF16, "d3qn"])]["seeds"].min()) < 2:
        return line + " fp32 stays the default until both sides have the seeds to be compared."
    if r.poi_low > 0.5:
        return line + " The choice it supports: fp32 (the default); bf16 autocast costs return here."
    use = "it may be used for its speed on a CPU with native bf16 (lesson 09), fp32 staying the default"
    if r.poi_high < 0.5:
        return line + f" bf16 learns no worse here (it is ahead, which a precision should not cause): {use}."
    return line + (" bf16 is not shown apart from fp32 within the seeds' noise (which is not a proof that they are "
                   f"the same): {use}.")  # fmt: skip
