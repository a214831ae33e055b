"""Every way an episode ends, in every buffer and in the loop, against a brute-force reference.

An episode ends by ``terminated`` (no bootstrap), by ``truncated`` (a time limit: the bootstrap stays), by a lost
life in Atari's training variant (``terminated`` for learning while the game, and the stream of frames, goes on),
or is *abandoned*: a reset, or a resume, while it runs. An abandoned episode's partial n-step transitions must end
where it ended -- bootstrapping from its own last observation, never from the next episode's -- and must not leak
into the next episode. The reference below knows which episode every transition belongs to from the generator
itself (not by comparing observations, as the buffer does), and computes every n-step return, discount, terminal
flag and bootstrap state from that list."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from seeklib.buffers import PrioritizedReplayBuffer, ReplayBuffer
from seeklib.buffers.frame_buffer import FrameReplayBuffer, PrioritizedFrameReplayBuffer

H = 3  # tiny frames: the logic does not depend on their size
ENDS = ("go", "term", "trunc", "life", "abandon")


@dataclass
class Record:
    stream: int
    episode: int  # the learning episode: a new one after every end of any kind
    obs: np.ndarray
    action: int
    reward: float
    next_obs: np.ndarray
    terminated: bool
    truncated: bool


class Reference:
    """The transitions in the order they were added, and what each must be sampled as."""

    def __init__(self, n_step: int, gamma: float):
        self.n, self.gamma = n_step, gamma
        self.records: list[Record] = []
        self.by_stream: dict[int, list[int]] = {}

    def add(self, rec: Record) -> int:
        self.records.append(rec)
        self.by_stream.setdefault(rec.stream, []).append(len(self.records) - 1)
        return len(self.records) - 1

    def expected(self, i: int):
        """``(obs, action, R, bootstrap obs, terminated, m)`` of transition ``i``, or ``None`` if its window is not
        complete yet (fewer than n steps known and its episode still running)."""
        rec = self.records[i]
        order = self.by_stream[rec.stream]
        p = order.index(i)
        ret, m, done, boot = 0.0, 0, False, None
        for k in range(self.n):
            if p + k >= len(order):
                return None  # the episode runs on and the window is not complete
            r = self.records[order[p + k]]
            if r.episode != rec.episode:
                break  # the episode ended here without a flag (abandoned): cut, bootstrap from its own last state
            ret += self.gamma**k * r.reward
            m += 1
            boot = r.next_obs
            if r.terminated:
                done = True
                break
            if r.truncated:
                break
        return rec.obs, rec.action, ret, boot, done, m

    def sampleable(self) -> list[int]:
        return [i for i in range(len(self.records)) if self.expected(i) is not None]


class Streams:
    """``n_envs`` streams of frame stacks; ``step(ends)`` advances each by one transition that ends its episode as
    ``ends[s]`` says: ``go`` (runs on), ``term`` (game over), ``trunc`` (time limit), ``life`` (a lost life:
    terminated, the frames go on), ``abandon`` (runs on as far as the transition says, then a reset)."""

    def __init__(self, n_envs: int, rng: np.random.Generator, frame_shape=(H, H)):
        self.rng, self.shape, self.n = rng, frame_shape, n_envs
        self.episode = 0
        self.obs = [self._first() for _ in range(n_envs)]
        self.ep = [self._new_episode() for _ in range(n_envs)]

    def _new_episode(self) -> int:
        self.episode += 1
        return self.episode

    def _first(self) -> np.ndarray:
        f = self.rng.integers(0, 256, self.shape, dtype=np.uint8)
        if self.rng.random() < 0.5:  # ale-py pads the first stack with zeros, gymnasium repeats the first frame
            return np.stack([np.zeros_like(f)] * 3 + [f])
        return np.stack([f] * 4)

    def step(self, s: int, end: str):
        obs = self.obs[s]
        nxt = np.concatenate([obs[1:], self.rng.integers(0, 256, (1, *self.shape), dtype=np.uint8)])
        rec = Record(s, self.ep[s], obs, int(self.rng.integers(6)), float(self.rng.integers(-3, 4)), nxt,
                     end in ("term", "life"), end == "trunc")  # fmt: skip
        if end == "go":
            self.obs[s] = nxt
        elif end == "life":  # a new learning episode on the same frames
            self.obs[s], self.ep[s] = nxt, self._new_episode()
        else:
            self.abandon(s)
        return rec

    def abandon(self, s: int) -> None:
        self.obs[s], self.ep[s] = self._first(), self._new_episode()


def _check_samples(buf, ref: Reference, slot_to: dict[int, int], batch: int) -> None:
    s = buf.sample(batch)
    for j, g in enumerate(s.indices):
        want = ref.expected(slot_to[int(g)])
        assert want is not None, "sampled a transition whose n-step window is not complete"
        obs, action, ret, boot, done, m = want
        np.testing.assert_array_equal(s.obs[j], obs)
        assert s.actions[j] == action
        assert s.rewards[j] == pytest.approx(ret, abs=1e-5)
        np.testing.assert_array_equal(s.next_obs[j], boot)  # the episode's own state, never the next one's
        assert s.terminated[j] == float(done)
        assert s.n_steps[j] == m and s.discounts[j] == pytest.approx(ref.gamma**m, rel=1e-6)


def _frame_buffer(prioritized, capacity, n_envs, n_step, gamma, seed=0):
    cls = PrioritizedFrameReplayBuffer if prioritized else FrameReplayBuffer
    return cls(capacity, n_envs=n_envs, n_step=n_step, gamma=gamma, frame_shape=(H, H), seed=seed)


@settings(max_examples=40, deadline=None)
@given(
    n_envs=st.integers(1, 3),
    n_step=st.integers(1, 5),
    prioritized=st.booleans(),
    steps=st.integers(1, 90),
    seed=st.integers(0, 2**16),
    p_end=st.sampled_from([0.0, 0.1, 0.4, 1.0]),
    weights=st.sampled_from([(1, 1, 1, 1), (0, 0, 0, 1), (1, 0, 1, 0), (0, 1, 0, 2)]),  # term, trunc, life, abandon
    resume_every=st.sampled_from([None, 5, 17]),
    wrap=st.booleans(),
)
# found by a CI run of 2026-12-24: 85 one-step episodes overflowed the 420 slots the test had sized as "no wrap"
@example(n_envs=1, n_step=1, prioritized=False, steps=85, seed=0, p_end=1.0, weights=(0, 0, 0, 1),
         resume_every=None, wrap=False)  # fmt: skip
def test_frame_buffer_n_step_returns_for_every_way_an_episode_ends(
    n_envs, n_step, prioritized, steps, seed, p_end, weights, resume_every, wrap
):
    """Any mix of the five ends (and a resume now and then: the buffer saved, loaded into a fresh one, and every
    stream's episode abandoned, as ``train`` does): every sampled transition is the reference's, and, while the
    ring has not wrapped, the buffer holds exactly the reference's complete transitions."""
    gamma = 0.8
    rng = np.random.default_rng(seed)
    # frame slots per stream: an episode's first stack costs 4 and each step 1 more, so a run of one-step episodes
    # (every end "abandon") needs 5 slots a transition; without wrap there is room for that worst case
    capacity = n_envs * (4 * (4 + n_step) + (5 if wrap else 5 * steps))
    buf = _frame_buffer(prioritized, capacity, n_envs, n_step, gamma)
    ref, streams, slot_to = Reference(n_step, gamma), Streams(n_envs, rng), {}
    p = np.asarray(weights, float)
    for t in range(steps):
        for s in range(n_envs):
            end = "go" if rng.random() >= p_end or p.sum() == 0 else ENDS[1 + rng.choice(4, p=p / p.sum())]
            rec = streams.step(s, end)
            slot = buf.add(rec.obs, rec.action, rec.reward, rec.next_obs, rec.terminated, rec.truncated, env_index=s)
            slot_to[slot] = ref.add(rec)
        if resume_every and t % resume_every == resume_every - 1:
            fresh = _frame_buffer(prioritized, capacity, n_envs, n_step, gamma, seed=t)
            fresh.load_state_dict(buf.state_dict())
            buf = fresh
            for s in range(n_envs):
                streams.abandon(s)  # the resumed run starts fresh episodes
        if len(buf):
            _check_samples(buf, ref, slot_to, 8)
    if not wrap:
        assert len(buf) == len(ref.sampleable())


def test_an_abandoned_episode_is_cut_where_it_stopped():
    """By hand: 3-step returns, an episode abandoned after 2 steps. Its two transitions become sampleable at the
    reset, with 2- and 1-step returns that bootstrap (not terminal) from its own last state, and the next
    episode's first transition starts a window of its own."""
    rng = np.random.default_rng(0)
    buf = FrameReplayBuffer(200, n_step=3, gamma=0.5, frame_shape=(H, H), seed=0)
    streams, ref, slot_to = Streams(1, rng), Reference(3, 0.5), {}
    for end in ("go", "abandon"):
        rec = streams.step(0, end)
        rec.reward = 1.0 if end == "go" else 2.0
        slot = buf.add(rec.obs, rec.action, rec.reward, rec.next_obs, False, False)  # add returns the slot
        slot_to[slot] = ref.add(rec)
    assert len(buf) == 0  # the episode may still go on: no window is complete
    rec = streams.step(0, "go")
    slot = buf.add(rec.obs, rec.action, 4.0, rec.next_obs, False, False)  # the next episode's first step
    rec.reward = 4.0
    slot_to[slot] = ref.add(rec)
    assert len(buf) == 2  # the abandoned episode's two transitions, cut; the new one waits for its n steps
    s = buf.sample(32)
    got = {int(m): (float(r), float(te), float(d)) for r, te, d, m in
           zip(s.rewards, s.terminated, s.discounts, s.n_steps)}  # fmt: skip
    assert got == {2: (1.0 + 0.5 * 2.0, 0.0, 0.25), 1: (2.0, 0.0, 0.5)}
    for j in range(len(s.indices)):
        np.testing.assert_array_equal(s.next_obs[j], ref.records[1].next_obs)  # its own last state
    _check_samples(buf, ref, slot_to, 16)


@pytest.mark.parametrize("prioritized", [False, True])
@settings(max_examples=25, deadline=None)
@given(steps=st.integers(1, 60), seed=st.integers(0, 2**16), resume_every=st.sampled_from([None, 4, 11]))
def test_vector_buffers_store_every_end_as_given(prioritized, steps, seed, resume_every):
    """One-step buffers: a transition carries its own next observation and flags, whatever ended its episode
    (an abandoned one: neither flag, and its own last observation, not the reset one)."""
    rng = np.random.default_rng(seed)
    space = gym.spaces.Box(-1e3, 1e3, (2,), np.float32)
    cls = PrioritizedReplayBuffer if prioritized else ReplayBuffer

    def make():
        return cls(200, space, gym.spaces.Discrete(3), seed=0)

    buf, recs, episode, obs = make(), {}, 0, np.array([0.0, 0.0], np.float32)
    for t in range(steps):
        end = ENDS[rng.integers(5)]
        nxt = np.array([episode, t + 1], np.float32)
        slot = buf.add(obs, t % 3, float(t), nxt, end in ("term", "life"), end == "trunc")
        recs[slot] = (obs, nxt, end)
        obs = nxt if end in ("go", "life") else np.array([episode + 1000, 0], np.float32)
        episode += end != "go"
        if resume_every and t % resume_every == 0:
            fresh = make()
            fresh.load_state_dict(buf.state_dict())
            buf, obs = fresh, np.array([episode + 5000, 0], np.float32)  # the resumed run resets
    s = buf.sample(min(len(buf), 32))
    for j, g in enumerate(s.indices):
        o, nxt, end = recs[int(g)]
        np.testing.assert_array_equal(s.obs[j], o)
        np.testing.assert_array_equal(s.next_obs[j], nxt)
        assert (s.terminated[j], s.truncated[j]) == (float(end in ("term", "life")), float(end == "trunc"))


# ---- the loop --------------------------------------------------------------------------------------------------------
class Episodes(gym.Env):
    """Frame stacks that spell out (episode k, step t) in the newest frame. Episode k terminates at t = 3 when
    k % 3 == 0, is truncated at t = 4 when k % 3 == 1, and terminates at t = 7 when k % 3 == 2. ``reset(seed=s)``
    starts at episode s (a resumed run's reset seeds differ from the first run's), ``reset()`` at the next one."""

    observation_space = gym.spaces.Box(0, 255, (4, 84, 84), np.uint8)
    action_space = gym.spaces.Discrete(3)

    @staticmethod
    def frame(k: int, t: int) -> np.ndarray:
        f = np.full((84, 84), (k * 31 + t * 7) % 256, np.uint8)
        f[0, :4] = [k % 256, (k // 256) % 256, k // 65536, t]
        return f

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = seed if seed is not None else self.k + 1
        self.t = 0
        self.stack = np.stack([self.frame(self.k, 0)] * 4)
        return self.stack.copy(), {}

    def step(self, action):
        self.t += 1
        self.stack = np.concatenate([self.stack[1:], self.frame(self.k, self.t)[None]])
        length = (3, 4, 7)[self.k % 3]
        ends = self.t == length
        return self.stack.copy(), float(self.t), ends and self.k % 3 != 1, ends and self.k % 3 == 1, {}


def _recording_d3qn(seen: list):
    from seeklib.agents.d3qn import D3QNAgent, D3QNConfig

    cfg = D3QNConfig(buffer_size=400, batch_size=4, learning_starts=10**6, hidden=16, num_envs=1, n_step=3,
                     gamma=0.5)  # fmt: skip
    agent = D3QNAgent(Episodes.observation_space, Episodes.action_space, cfg, device="cpu", seed=0)
    agent.make_replay(1)
    observe, ended = agent.observe_batch, []

    def record(obs, actions, rewards, next_obs, terminated, truncated):
        for i in range(len(actions)):
            seen.append((obs[i].copy(), int(actions[i]), float(rewards[i]), next_obs[i].copy(), bool(terminated[i]),
                         bool(truncated[i])))  # fmt: skip
        observe(obs, actions, rewards, next_obs, terminated, truncated)

    agent.observe_batch = record
    agent.on_episode_end = lambda: ended.append(len(seen))
    return agent, ended


def test_the_loop_ends_episodes_every_way_and_a_resume_abandons_the_one_running(tmp_path):
    """``train`` for 24 steps (the checkpoint falls 3 steps into episode 5), then a fresh agent resumed to 50.
    What the agent was handed: each episode's own last state at its end, the env's flags, the reset state after
    each end, and after the resume a fresh episode (not the continuation). What the frame buffer made of it: every
    3-step return against the reference, with episode 5 cut at the resume (bootstrapping from its own step 3), and
    no episode bleeding into the next. The log: one row per finished episode, none for the abandoned one."""
    import pandas as pd

    from seeklib.runs import RunDir
    from seeklib.train import StopAt, train

    seen: list = []
    agent, ended = _recording_d3qn(seen)
    kw = {"eval_every": 0, "progress": False}
    store = lambda: RunDir(tmp_path, checkpoint_every=24, log_every=10**6)  # noqa: E731
    train(agent, lambda train=True: Episodes(), 50, store(), callbacks=[StopAt(24)], **kw)
    assert len(seen) == 24 and ended == [3, 7, 14, 17, 21]
    first = len(seen)
    resumed, ended2 = _recording_d3qn(seen)
    train(resumed, lambda train=True: Episodes(), 50, store(), resume=True, **kw)
    assert len(seen) == 50

    ref, episode = Reference(3, 0.5), 0
    for i, (obs, a, r, nxt, te, tr) in enumerate(seen):
        k, t = int(nxt[-1, 0, 0]) + 256 * int(nxt[-1, 0, 1]) + 65536 * int(nxt[-1, 0, 2]), int(nxt[-1, 0, 3])
        assert (int(obs[-1, 0, 3]), t) == (t - 1, t)  # the next state is this episode's, never a reset one
        length = (3, 4, 7)[k % 3]
        assert (te, tr) == (t == length and k % 3 != 1, t == length and k % 3 == 1), (i, k, t)
        if i == first:
            assert k > 1000 and t == 1, "the resumed run must start a fresh episode (reset seeds it has not used)"
            episode += 1  # the episode in progress at the checkpoint was abandoned
        elif i > 0 and not np.array_equal(obs, seen[i - 1][3]):
            episode += 1
            assert seen[i - 1][4] or seen[i - 1][5], "a new episode only after an end"
        ref.add(Record(0, episode, obs, a, r, nxt, te, tr))
    assert int(seen[first - 1][3][-1, 0, 3]) == 3 and not (seen[first - 1][4] or seen[first - 1][5])

    buf = resumed.replay
    assert len(buf) == len(ref.sampleable())
    s = buf.sample(256)
    for j in range(len(s.actions)):
        matches = [i for i, rec in enumerate(ref.records) if np.array_equal(rec.obs, s.obs[j])]
        obs, action, ret, boot, done, m = ref.expected(matches[-1])
        assert s.rewards[j] == pytest.approx(ret) and s.terminated[j] == done and s.n_steps[j] == m
        np.testing.assert_array_equal(s.next_obs[j], boot)
    for i in range(first - 3, first):  # episode 5's three transitions before the checkpoint
        np.testing.assert_array_equal(ref.expected(i)[3], seen[first - 1][3])  # bootstrap from its step 3
    rows = pd.read_csv(tmp_path / "progress.csv").dropna(subset=["episode_return"])
    # episodes 0-4, then five after the resume; episode 5 (7 steps, abandoned after 3) is never logged
    assert rows["episode_length"].astype(int).tolist() == [3, 4, 7, 3, 4, 3, 4, 7, 3, 4]
    assert len(rows) == len(ended) + len(ended2)


class LifeGames:
    """Stands in for ale-py's vector env of one game in the training variant: 3 lives, a life lost every 4th
    step (``terminated``; the game, and its frames, go on), a new game after the last life (same-step
    autoreset: the first frames of the next game, the last ones in ``final_obs``)."""

    def __init__(self, *a, **k):
        self.single_action_space = gym.spaces.Discrete(3)
        self.game, self.t, self.lives = 0, 0, 3

    def _stack(self):
        f = [Episodes.frame(self.game, max(0, self.t - j)) for j in (3, 2, 1, 0)]
        return np.stack(f)[None]

    def reset(self, seed=None):
        return self._stack(), {"lives": np.array([self.lives])}

    def step(self, actions):
        self.t += 1
        obs, lost = self._stack(), self.t % 4 == 0
        self.lives -= lost
        final = obs.copy()
        if self.lives == 0:
            self.game, self.t, self.lives = self.game + 1, 0, 3
            obs = self._stack()
        info = {"lives": np.array([self.lives]), "final_obs": final}  # at a game over: the new game's lives
        return obs, np.array([float(self.t % 3) - 1]), np.array([lost]), np.array([False]), info

    def close(self):
        pass


def test_a_lost_life_ends_the_learning_episode_and_the_game_goes_on(monkeypatch):
    """Atari's training variant through ``train_d3qn``: a lost life is ``terminated`` (windows stop there, no
    bootstrap), the next transition continues on the same frames, and only a game over ends a logged episode."""
    import seeklib.envs.atari as atari
    from seeklib.train_atari import train_d3qn

    monkeypatch.setattr(atari, "make_atari_vector", LifeGames)
    monkeypatch.setattr(atari, "fire_action_index", lambda venv: None)
    seen: list = []
    agent, ended = _recording_d3qn(seen)
    out = train_d3qn("BreakoutNoFrameskip-v4", 30, None, agent=agent, eval_episodes=0, progress=False,
                     device="cpu", num_envs=1)  # fmt: skip
    assert out["episodes"] == 2  # games over at steps 12 and 24: the lost lives end no logged episode
    ref, episode = Reference(3, 0.5), 0
    for i, (obs, a, r, nxt, te, tr) in enumerate(seen):
        assert te == ((i + 1) % 4 == 0) and not tr
        if i and seen[i - 1][4]:
            episode += 1
            if (i % 12) != 0:  # after a lost life (not a game over) the frames go on
                np.testing.assert_array_equal(obs, seen[i - 1][3])
        ref.add(Record(0, episode, obs, a, r, nxt, te, tr))
    s = agent.replay.sample(128)
    for j in range(len(s.actions)):
        i = [i for i, rec in enumerate(ref.records) if np.array_equal(rec.obs, s.obs[j])][-1]
        _, _, ret, boot, done, m = ref.expected(i)
        assert s.rewards[j] == pytest.approx(ret) and s.terminated[j] == done and s.n_steps[j] == m
        np.testing.assert_array_equal(s.next_obs[j], boot)
    assert s.terminated.any() and (s.n_steps < 3).any()  # windows stopped at lost lives were drawn


def test_a_seeded_reset_in_the_middle_of_an_atari_game_starts_a_new_game():
    """The training variant's ``reset()`` after a lost life is soft (the game goes on), but ``reset(seed=s)`` is
    always a new game: a run's first reset, or an evaluation's, must not continue a game left in the middle."""
    from seeklib.envs.atari import make_atari

    env = make_atari("BreakoutNoFrameskip-v4", train=True)
    first, info = env.reset(seed=4)
    for _ in range(40):
        env.step(1)  # FIRE: the ball is in play, frames change
    again, info_again = env.reset(seed=4)
    np.testing.assert_array_equal(again, first)
    assert info_again["episode_frame_number"] == info["episode_frame_number"] and info_again["lives"] == 5
    env.close()


@pytest.mark.parametrize("end", ["terminated", "truncated"])
def test_an_episodes_last_windows_are_sampleable_as_soon_as_it_ends(end):
    """n = 3: while an episode runs, its last two transitions wait for the steps their returns need; the step that
    ends it, terminated or truncated, completes them all, before any next episode begins."""
    from seeklib.buffers.frame_buffer import FrameReplayBuffer

    buf = FrameReplayBuffer(64, n_step=3, frame_shape=(2, 2))
    frames = [np.full((2, 2), t, np.uint8) for t in range(12)]
    for t in range(5):
        obs, nxt = np.stack(frames[t : t + 4]), np.stack(frames[t + 1 : t + 5])
        last = t == 4
        buf.add(obs, 0, 1.0, nxt, last and end == "terminated", last and end == "truncated")
        assert len(buf) == (5 if last else max(0, t - 1))
