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
    rendering = gymnasium.make(ENV_ID, objects="sugar_box", robot="free", render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(rendering.unwrapped)
    rendering.close()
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
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)  # before reset
    env.reset(seed=0)
    for bad in (8, -1, 1.7, np.float64(2), "3", True, np.nan, None, np.array([1, 2])):
        with pytest.raises(ValueError, match="integer 0-7"):
            env.step(bad)  # type: ignore[arg-type]
    env.step(np.int64(2))  # numpy integers and 0-d arrays are actions
    env.step(np.array(3))
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"pos": 3})
    with pytest.raises(ValueError, match="not one of"):
        env.reset(options={"object": "mug"})
    env.close()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)  # after close
    with pytest.raises(viewgrasp.ConfigError, match="0-9"):
        NextBestViewEnv(objects="sugar_box", poses=(12,))
    for kwargs, match in (
        ({"poses": ()}, "non-empty list"),
        ({"robot": "ur5"}, "unknown robot"),
        ({"detector": "nope"}, "detector"),
        ({"max_views": 2.9}, "max_views"),
        ({"hold_bonus": float("nan")}, "hold_bonus"),
        ({"render_mode": "human"}, "render_mode"),
    ):
        with pytest.raises(viewgrasp.ConfigError, match=match):
            NextBestViewEnv(objects="sugar_box", **kwargs)  # type: ignore[arg-type]


def test_an_episode_over_at_home_ends_at_the_first_step_and_then_refuses_steps() -> None:
    # max_views=1: the home view is the last; the first step says so (truncated, no view's
    # cost), and the next step is an error until reset.
    env = NextBestViewEnv(objects="sugar_box", robot="free", max_views=1)
    _, info = env.reset(seed=0)
    assert info["stop_reason"] is not None and info["views"] == 1
    _, reward, terminated, truncated, info = env.step(0)
    stopped_on_grasp = info["stop_reason"] == "grasp_found"
    assert (terminated, truncated) == (stopped_on_grasp, not stopped_on_grasp)
    assert reward == (env.hold_bonus if info.get("holds") else 0.0)
    assert "holds" in info or not stopped_on_grasp  # a grasp at home is checked and rewarded
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step(0)
    env.reset(seed=1)  # and a new episode plays again
    env.close()


def test_reset_options_pick_the_object_and_pose_and_render_shows_the_depth() -> None:
    env = gymnasium.make(ENV_ID, objects="sugar_box,mug", robot="free", render_mode="rgb_array")
    _, info = env.reset(seed=0, options={"object": "mug", "pose": 3})
    assert (info["object"], info["pose"]) == ("025_mug", 3)
    picture = env.render()
    assert picture.dtype == np.uint8 and picture.shape == (480, 640, 3)
    assert picture.max() > 200 and (picture == 0).all(axis=2).any()  # near bright, none black
    env.close()


def test_objects_may_be_a_list_and_a_bad_name_says_which() -> None:
    env = NextBestViewEnv(objects=["sugar_box", "mug"], robot="free")
    assert env.objects == ("004_sugar_box", "025_mug")
    env.close()
    # A ConfigError (a ValueError) as every other bad setting: `except ValueError` takes them all.
    with pytest.raises(viewgrasp.ConfigError, match=r"unknown object 'bwol' \(did you mean"):
        NextBestViewEnv(objects=["mug", "bwol"], robot="free")
    with pytest.raises(viewgrasp.ConfigError, match="names or a comma-separated string"):
        NextBestViewEnv(objects=["mug", 3], robot="free")  # type: ignore[list-item]


def test_the_map_shows_the_unseen_space_and_the_camera_turns_smoothly() -> None:
    # The map's channels are shares of each cell's voxels: the unknown space behind the
    # object's surface shows in cells that also hold surface, where a one-state map called them
    # occupied. The camera's axes change little with a 20 deg move (a quaternion's sign may
    # flip there).
    env = NextBestViewEnv(objects="003_cracker_box", robot="free")
    obs, _ = env.reset(seed=0)
    shares = obs["map"]
    np.testing.assert_allclose(shares.sum(axis=0), 1.0, atol=1e-6)
    both = (shares[0] > 0) & (shares[2] > 0)  # cells holding unknown and occupied voxels
    assert both.sum() > 20
    grid = env.unwrapped._explorer.volume.grid()
    assert shares[0].mean() == pytest.approx((grid.states == 0).mean(), abs=1e-6)
    before = obs["camera"]
    for action in (0, 1, 2):
        obs, *_, info = env.step(action)
        assert info["move"] == "moved", info  # a view was taken
        after = obs["camera"]
        # Two unit axes turned by 20 deg move by 2 sin(10 deg) = 0.35 each: 0.49 at most.
        assert 0.0 < np.linalg.norm(after[3:] - before[3:]) < 0.5
        before = after
    env.close()


@pytest.mark.parametrize("robot", ["free", "panda"])
def test_the_environment_copies_and_goes_on_as_the_original(robot: str) -> None:
    import copy
    import pickle

    env = NextBestViewEnv(objects="sugar_box", robot=robot)
    env.reset(seed=1)
    env.step(2)
    for twin in (copy.deepcopy(env), pickle.loads(pickle.dumps(env))):
        for action in (3, 5):  # the arm's copy plans its moves in its own PyBullet world
            ours, theirs = env.step(action), twin.step(action)
            for key in ours[0]:
                np.testing.assert_array_equal(ours[0][key], theirs[0][key])
            assert ours[1:4] == theirs[1:4]
            assert ours[4]["move"] == theirs[4]["move"]
            if ours[2] or ours[3]:
                break
        twin.close()
        env.reset(seed=1)
        env.step(2)
    env.close()
