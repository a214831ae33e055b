"""Listings 1-2 of seed 003: shapes for the listings' inputs, the 2880 flatten size, the init ranges."""

import math

import pytest
import torch

from seeklib.nets.seed_ddpg import AIRSIM_FRAME_HW, SEED_FLATTEN, SeedActor, SeedCritic, flatten_size

torch.set_num_threads(1)


def test_flatten_size_of_the_airsim_frame_is_the_listings_2880():
    assert flatten_size((12, *AIRSIM_FRAME_HW)) == SEED_FLATTEN == 2880
    # hand computation, stage by stage through the nets' own layers: conv 3x3 with padding 2 adds 2, pool 3 divides
    # by 3: 144 -> (146 // 3 = 48) -> (50 // 3 = 16) -> (padding 1: 16 // 3 = 5); 256 -> 86 -> 29 -> 9; 64 x 5 x 9
    torso = SeedActor((12, *AIRSIM_FRAME_HW)).torso
    x = torch.zeros(1, 12, *AIRSIM_FRAME_HW)
    shapes = []
    for conv in (torso.conv1, torso.conv2, torso.conv3):
        x = torso.pool(conv(x))
        shapes.append(tuple(x.shape[1:]))
    assert shapes == [(64, 48, 86), (128, 16, 29), (64, 5, 9)]
    assert torso(torch.zeros(1, 12, *AIRSIM_FRAME_HW, dtype=torch.uint8)).shape == (1, 2880)
    assert flatten_size((12, 64, 64)) == 64 * 2 * 2
    assert flatten_size((3, 32, 32)) == 64


@pytest.mark.parametrize("hw", [AIRSIM_FRAME_HW, (64, 64)])
def test_shapes_for_the_listings_inputs(hw):
    actor, critic = SeedActor((12, *hw), action_dim=3), SeedCritic((12, *hw), action_dim=3)
    assert actor.fc1.in_features == flatten_size((12, *hw)) + 12 // 3
    assert critic.fc1.in_features == flatten_size((12, *hw)) + 4 + 3
    assert (actor.fc1.out_features, actor.fc2.out_features, actor.fc3.out_features) == (512, 64, 3)
    assert (critic.fc2.out_features, critic.fc3.out_features) == (64, 1)
    convs = [actor.torso.conv1[0], actor.torso.conv2[0], actor.torso.conv3[0]]
    assert [c.out_channels for c in convs] == [64, 128, 64]
    assert [c.padding for c in convs] == [(2, 2), (2, 2), (1, 1)] and all(c.stride == (1, 1) for c in convs)
    image = torch.randint(0, 256, (2, 12, *hw), dtype=torch.uint8)
    sensor = torch.rand(2, 4)
    a = actor(image, sensor)
    assert a.shape == (2, 3) and a.abs().max() <= 1.0
    assert critic(image, sensor, a).shape == (2,)


def test_init_ranges():
    actor, critic = SeedActor((12, 64, 64)), SeedCritic((12, 64, 64))
    for net in (actor, critic):
        assert net.fc3.weight.abs().max() <= 3e-3
        bound = 1 / math.sqrt(net.fc1.weight.shape[0])  # fanin_init uses size[0], as the DDPG ports do
        assert net.fc1.weight.abs().max() <= bound
    assert isinstance(critic.relu, torch.nn.LeakyReLU)


def test_too_small_or_bad_images_fail_clearly():
    with pytest.raises(ValueError, match="too small"):
        flatten_size((12, 10, 10))
    with pytest.raises(ValueError, match="multiple of 3"):
        SeedActor((4, 64, 64))
