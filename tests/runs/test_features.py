"""The crawler's feature matrices: tile codes that do not depend on the bucket count, kinematic features from
forward kinematics, named sets and their errors, and feature agents built and checkpointed by the runs layer.
"""

from __future__ import annotations

import numpy as np
import pytest

from crawler.envs import EnvConfig
from crawler.errors import CrawlerError
from crawler.runs.config import agent_for
from crawler.runs.features import (
    FEATURE_SETS,
    TILINGS,
    feature_count,
    feature_matrix,
    joint_moves,
    kinematic_features,
    tile_features,
)


@pytest.fixture(scope="module")
def default_env():
    env = EnvConfig().make()
    yield env
    env.close()


def test_tiles_activate_one_tile_per_tiling_in_the_actions_block(default_env) -> None:
    features = tile_features(default_env)
    n_states, n_actions, n_features = features.shape
    assert (n_states, n_actions) == (117, 4) and n_features % 4 == 0
    block = n_features // 4
    assert set(np.unique(features)) == {0.0, 1.0}
    for action in range(4):
        inside = features[:, action, action * block : (action + 1) * block]
        assert (inside.sum(axis=1) == TILINGS).all()
        assert features[:, action].sum() == inside.sum()  # nothing outside its own block


def test_tiles_do_not_depend_on_the_bucket_count(default_env) -> None:
    # 17 x 25 buckets over the same ranges hold the 9 x 13 angles at every other bucket.
    fine = EnvConfig(arm_buckets=17, hand_buckets=25).make()
    try:
        coarse_tiles, fine_tiles = tile_features(default_env), tile_features(fine)
        for state in range(default_env.n_states):
            arm, hand = default_env.buckets(state)
            np.testing.assert_array_equal(coarse_tiles[state], fine_tiles[fine.state_index(2 * arm, 2 * hand)])
    finally:
        fine.close()


def test_hand_tip_forward_kinematics(default_env) -> None:
    # Arm hinge at (0.15, 0.04) from the torso's centre; arm 0.14 m, hand 0.12 m.
    tips = default_env.physics.hand_tip_positions(np.radians([0.0, 0.0]), np.radians([0.0, -90.0]))
    np.testing.assert_allclose(tips, [[0.41, 0.04], [0.29, -0.08]], atol=1e-9)


def test_kinematic_features_are_scaled_and_say_where_the_tip_is(default_env) -> None:
    features = kinematic_features(default_env)
    assert features.shape == (117, 4, 8)
    assert np.abs(features).max() <= 1.0 + 1e-12
    assert (features[:, :, 0] == 1.0).all()  # the bias
    planted = features[:, 0, 3]
    # The middle state (arm 0 degrees, hand -75) reaches below the floor in the flat pose: planted. Arm up and
    # hand straight (30 and 0 degrees) it is 0.21 m up.
    assert planted[default_env.state_index(4, 6)] == 1.0 and planted[default_env.state_index(8, 12)] == 0.0


def test_named_sets_join_and_unknown_ones_are_refused(default_env) -> None:
    joined = feature_matrix(default_env, "tiles+kinematic")
    assert joined.shape[2] == tile_features(default_env).shape[2] + 8
    for bad in ("", "tile", "tiles+", "tiles+bogus"):
        with pytest.raises(CrawlerError, match="unknown feature set"):
            feature_matrix(default_env, bad)


def test_agent_for_builds_the_features_and_a_checkpoint_restores_them(default_env) -> None:
    agent = agent_for(default_env, "approx", seed=0)
    assert agent.hyperparameters()["feature_set"] == "tiles+kinematic"
    np.testing.assert_array_equal(agent._features[:, :, :-8], tile_features(default_env))
    lspi = agent_for(default_env, "lspi", seed=0, feature_set="kinematic")
    rebuilt = type(lspi).from_state_dict(lspi.state_dict())
    np.testing.assert_array_equal(rebuilt._features, kinematic_features(default_env))


@pytest.mark.slow  # 5 s: every feature set built at two grids (2026-12-22)
def test_every_feature_count_is_known_before_building(default_env) -> None:
    for name in FEATURE_SETS:
        assert feature_count(default_env, name) == feature_matrix(default_env, name).shape[2], name


@pytest.mark.parametrize("robot", ["physics", "classic"])
def test_joint_moves_are_degrees_that_mean_the_same_on_every_grid(robot: str) -> None:
    envs = [EnvConfig(robot=robot, arm_buckets=a, hand_buckets=h).make() for a, h in ((9, 13), (17, 25))]
    try:
        coarse, fine = (joint_moves(env) for env in envs)
        assert coarse.shape == (117, 4, 5) and fine.shape == (425, 4, 5)
        np.testing.assert_array_equal(coarse[:, :, 4], 1.0)
        # The state (arm 1, hand 2) of 9 x 13 is (arm 2, hand 4) of 17 x 25: the same angles, half the steps.
        np.testing.assert_allclose(fine[2 * 25 + 4, :, :2], coarse[1 * 13 + 2, :, :2])
        np.testing.assert_allclose(fine[2 * 25 + 4, :, 2:4], coarse[1 * 13 + 2, :, 2:4] / 2)
        legal = envs[0].action_masks != 0
        moved = np.abs(coarse[:, :, 2:4]).sum(axis=2) > 0
        np.testing.assert_array_equal(moved, legal)  # an illegal move changes nothing
    finally:
        for env in envs:
            env.close()
