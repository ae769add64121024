"""gym.py: the Gymnasium environment passes Gymnasium's checker, resets by its seed, and a random
policy plays whole episodes whose rewards follow the rule (-1 a step, the bonus for a hold)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import viewgrasp.gym  # noqa: E402  (registers the environment)
from viewgrasp.gym import ENV_ID, NextBestViewEnv  # noqa: E402


def test_it_is_registered_and_passes_the_env_checker() -> None:
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(ENV_ID, objects="sugar_box,mug", robot="free")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker warns about what it finds doubtful
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_the_same_seed_gives_the_same_episode() -> None:
    env = NextBestViewEnv(objects="report", robot="free")
    first, info_a = env.reset(seed=3)
    again, info_b = env.reset(seed=3)
    assert (info_a["object"], info_a["pose"]) == (info_b["object"], info_b["pose"])
    for key in first:
        np.testing.assert_array_equal(first[key], again[key])
    a = env.step(2)
    env.reset(seed=3)
    b = env.step(2)
    np.testing.assert_array_equal(a[0]["map"], b[0]["map"])
    assert a[1:4] == b[1:4]
    env.close()


def test_a_random_policy_plays_episodes_to_their_end_with_the_arm() -> None:
    env = gymnasium.make(ENV_ID, objects="sugar_box,mug,003_cracker_box", robot="panda")
    rng = np.random.default_rng(0)
    for episode in range(3):
        obs, info = env.reset(seed=episode)
        assert env.observation_space.contains(obs)
        assert info["views"] == 1
        total, steps, done = 0.0, 0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(int(rng.integers(8)))
            assert env.observation_space.contains(obs)
            steps += 1
            total += float(reward)
            done = terminated or truncated
            if not done:
                assert reward == -1.0
            assert steps <= 10
        assert info["views"] <= 10
        if "holds" in info:  # ended on a grasp: -1, plus the bonus when it held
            assert reward == (9.0 if info["holds"] else -1.0)
            assert terminated and info["stop_reason"] == "grasp_found"
        assert total <= 10.0 - steps + 1
    env.close()


def test_bad_actions_and_poses_are_refused_with_what_is_valid() -> None:
    env = NextBestViewEnv(objects="sugar_box", robot="free")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="0-7"):
        env.step(8)
    env.close()
    with pytest.raises(viewgrasp.ConfigError, match="0-9"):
        NextBestViewEnv(objects="sugar_box", poses=(12,))


def test_objects_may_be_a_list_and_a_bad_name_says_which() -> None:
    env = NextBestViewEnv(objects=["sugar_box", "mug"], robot="free")
    assert env.objects == ("004_sugar_box", "025_mug")
    env.close()
    with pytest.raises(viewgrasp.UnknownObjectError, match=r"unknown object 'bwol' \(did you mean"):
        NextBestViewEnv(objects=["mug", "bwol"], robot="free")
    with pytest.raises(viewgrasp.ConfigError, match="names or a comma-separated string"):
        NextBestViewEnv(objects=["mug", 3], robot="free")  # type: ignore[list-item]
