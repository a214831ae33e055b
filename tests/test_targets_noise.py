"""Target-network updates and exploration noise against hand-computed values and known statistics."""

import math

import numpy as np
import pytest
import torch
from torch import nn

from seeklib.noise import GaussianNoise, OrnsteinUhlenbeckNoise, make_noise
from seeklib.targets import PeriodicHardUpdate, hard_update, soft_update


def nets():
    torch.manual_seed(0)
    online, target = (
        nn.Sequential(nn.Linear(2, 3), nn.BatchNorm1d(3)),
        nn.Sequential(nn.Linear(2, 3), nn.BatchNorm1d(3)),
    )
    with torch.no_grad():
        for p in online.parameters():
            p.fill_(1.0)
        for p in target.parameters():
            p.fill_(0.0)
    return online, target


def test_soft_update_by_hand():
    online, target = nets()
    soft_update(target, online, tau=0.1)
    for p in target.parameters():
        assert torch.allclose(p, torch.full_like(p, 0.1))  # 0.1 * 1 + 0.9 * 0
    soft_update(target, online, tau=0.1)
    for p in target.parameters():
        assert torch.allclose(p, torch.full_like(p, 0.19))  # 0.1 * 1 + 0.9 * 0.1
    assert target[1].num_batches_tracked == online[1].num_batches_tracked  # integer buffers copied


def test_hard_update_and_periodic_copy():
    online, target = nets()
    sync = PeriodicHardUpdate(period=30)
    copies = [sync.step(target, online) for _ in range(90)]
    assert [i + 1 for i, c in enumerate(copies) if c] == [30, 60, 90]
    for p, q in zip(target.parameters(), online.parameters()):
        assert torch.equal(p, q)
    online2, target2 = nets()
    hard_update(target2, online2)
    assert all(torch.equal(p, q) for p, q in zip(target2.parameters(), online2.parameters()))


def test_bad_target_arguments():
    online, target = nets()
    with pytest.raises(ValueError, match=r"tau must be in \(0, 1\]"):
        soft_update(target, online, 1.5)
    with pytest.raises(ValueError, match="period must be a positive"):
        PeriodicHardUpdate(0)


@pytest.mark.parametrize("form", ["standard", "seed"])
def test_ou_stationary_mean_and_variance(form):
    # Seed constants (eq. 12). The discrete process is AR(1): x' = a x + b g, a = 1 - theta dt,
    # b = sigma sqrt(dt) (standard) or sigma dt (seed), stationary var = b^2 / (1 - a^2).
    noise = OrnsteinUhlenbeckNoise(1, theta=0.15, mu=0.0, sigma=0.2, dt=0.01, form=form, seed=0)
    a = 1 - 0.15 * 0.01
    b = 0.2 * (math.sqrt(0.01) if form == "standard" else 0.01)
    expected_std = b / math.sqrt(1 - a * a)
    assert noise.stationary_std() == pytest.approx(expected_std)
    noise.x[:] = 0.0
    # many independent chains started in the stationary law, advanced a while: check mean and std
    chains = OrnsteinUhlenbeckNoise(20_000, form=form, seed=1)
    chains.x = chains.rng.standard_normal(20_000) * expected_std
    for _ in range(200):
        x = chains.sample()
    assert abs(x.mean()) < 4 * expected_std / math.sqrt(20_000)
    assert x.std() == pytest.approx(expected_std, rel=0.03)


def test_seed_form_is_ten_times_smaller_with_seed_constants():
    std = OrnsteinUhlenbeckNoise(1, form="standard").stationary_std()
    seed_std = OrnsteinUhlenbeckNoise(1, form="seed").stationary_std()
    assert std / seed_std == pytest.approx(10.0)  # sqrt(dt) / dt = 1 / sqrt(0.01)
    assert std == pytest.approx(0.2 / math.sqrt(2 * 0.15), rel=0.01)


def test_ou_mean_reversion_by_hand_and_reset():
    noise = OrnsteinUhlenbeckNoise(2, theta=0.15, mu=0.0, sigma=0.0, dt=0.01, seed=0)
    noise.x[:] = 1.0
    assert np.allclose(noise.sample(), 1.0 - 0.15 * 0.01)  # eq. 10 with sigma = 0
    noise.reset()
    assert np.all(noise.x == 0.0)


def test_gaussian_noise_and_factory():
    g = GaussianNoise(3, sigma=0.1, seed=0)
    s = np.stack([g.sample() for _ in range(20_000)])
    assert s.std() == pytest.approx(0.1, rel=0.02) and abs(s.mean()) < 0.003
    assert isinstance(make_noise("ou_seed", 3, 0.2), OrnsteinUhlenbeckNoise)
    with pytest.raises(ValueError, match="valid noises: ou, ou_seed, gaussian"):
        make_noise("pink", 3, 0.2)
    with pytest.raises(ValueError, match="valid forms"):
        OrnsteinUhlenbeckNoise(1, form="euler")
