"""agents.wrappers: the training wrappers and the order train.py chains them in."""

from __future__ import annotations

import numpy as np
import pytest

from agents.hyperparameters import Hyperparams
from agents.residual import ResidualSpec
from agents.vec_env import make_vec_env_for_sb3
from agents.wrappers import (
    VecFrameStackReset,
    VecNormalizeActions,
    VecRewardShift,
    frame_stack,
    wrapper_order,
)


def test_wrapper_order_puts_the_residual_first_and_stacks_under_normalisation_off_policy():
    """The residual reads the env's own observation; on-policy normalises then stacks (the
    zoo's order), off-policy stacks then normalises (the replay buffer stores the unnormalised
    stack)."""
    chain = {"residual": ResidualSpec(), "reward_shift": 0.9, "normalize": {}, "frame_stack": 4}
    assert wrapper_order(Hyperparams(algo="sac", **chain)) == ("residual", "reward_shift", "frame_stack", "normalize")
    assert wrapper_order(Hyperparams(algo="ppo", normalize={}, frame_stack=4, normalize_actions=True)) == (
        "normalize_actions", "normalize", "frame_stack")
    assert wrapper_order(Hyperparams(algo="ppo")) == ()
    assert wrapper_order(Hyperparams(algo="td3", frame_stack=1, normalize={})) == ("normalize",)


def test_normalize_actions_maps_minus_one_one_onto_the_duty_range():
    wrapped = VecNormalizeActions(make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=0))
    assert (wrapped.action_space.low, wrapped.action_space.high) == (-1.0, 1.0)
    np.testing.assert_allclose(wrapped.to_env(np.array([[-1.0], [0.0], [1.0], [3.0]])),
                               [[0.0], [0.5], [1.0], [1.0]])


def test_reset_padded_frame_stack_starts_with_copies_of_the_first_frame():
    """VecFrameStackReset: an episode's stack starts as copies of its first observation (reset
    and autoreset), later frames shift in newest-last, and terminal_observation is the stack of
    the episode's last frames, as SB3's VecFrameStack builds it."""
    env = VecFrameStackReset(make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=3, env_kwargs={"max_episode_steps": 4}), 3)
    d = 8
    obs = env.reset()
    assert obs.shape == (2, 3 * d)
    np.testing.assert_array_equal(obs[:, :d], obs[:, 2 * d:])
    np.testing.assert_array_equal(obs[:, d:2 * d], obs[:, 2 * d:])
    frames = [obs[:, 2 * d:]]
    action = np.full((2, 1), 0.37, dtype=np.float32)
    for k in range(4):
        obs, _, dones, infos = env.step(action)
        if k < 3:
            frames.append(obs[:, 2 * d:])
            assert not dones.any()
            np.testing.assert_array_equal(obs[:, d:2 * d], frames[-2])  # previous frame
    assert dones.all()
    # terminal stack: the frames of steps 2, 3, 4 (the last from the adapter's terminal_observation)
    for m in range(2):
        term = infos[m]["terminal_observation"]
        np.testing.assert_array_equal(term[:d], frames[2][m])
        np.testing.assert_array_equal(term[d:2 * d], frames[3][m])
    # the new episode's stack: copies of its reset frame
    np.testing.assert_array_equal(obs[:, :d], obs[:, 2 * d:])
    with pytest.raises(ValueError, match="frame_stack_padding"):
        frame_stack(env, 3, "edge")


def test_reward_shift_moves_every_step_and_a_termination_by_its_discounted_sum():
    """r - c on a held step and at the time limit (bootstrapped), r - c / (1 - gamma) when the
    ball is lost (full duty pulls it to the magnet in ~15 steps; at duty 0 it takes ~28 to fall
    out of range, beyond the 20-step limit): every action value moves by -c / (1 - gamma)."""
    kw = {"episode_seconds": 0.04}  # 20 steps
    plain, shifted = (make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=7, env_kwargs=kw) for _ in range(2))
    shifted = VecRewardShift(shifted, 0.9, 0.98)
    plain.reset(), shifted.reset()
    kinds = set()
    for _ in range(60):
        duty = np.array([[1.0], [0.0]], np.float32)
        plain.step_async(duty), shifted.step_async(duty)
        (_, r, d, infos), (_, r_s, d_s, _) = plain.step_wait(), shifted.step_wait()
        np.testing.assert_array_equal(d, d_s)
        for k in range(2):
            terminal = d[k] and not infos[k].get("TimeLimit.truncated", False)
            kinds.add("terminated" if terminal else "truncated" if d[k] else "step")
            assert r_s[k] == pytest.approx(r[k] - (0.9 / 0.02 if terminal else 0.9), abs=1e-5)
    assert kinds == {"terminated", "truncated", "step"}
    with pytest.raises(ValueError, match="gamma: expected a finite number in \\(0, 1\\), got 1.0"):
        VecRewardShift(plain, 0.9, 1.0)
    with pytest.raises(ValueError, match="reward_shift.*got nan"):
        VecRewardShift(plain, float("nan"), 0.98)


# (gymnasium's RescaleAction builds its float64 bounds into the env's float32 box)
@pytest.mark.filterwarnings("ignore:.*precision lowered by casting to float32:UserWarning")
def test_lqr_refuses_gymnasium_wrappers_that_change_what_it_reads_or_sends():
    """The controller decodes the env's own observation and sends its own duty: under
    NormalizeObservation it lost the ball in 75 steps, under RescaleAction(-1, 1) in 23, with no
    error. ClipAction and wrappers that keep both spaces (TimeLimit, episode statistics) pass; a
    sync vector env (no plant of its own) is refused with the native env as the way out."""
    import gymnasium as gym
    from gymnasium import wrappers
    from gymnasium.wrappers import vector as vector_wrappers

    from agents.lqr import make_lqr

    single = gym.make("MagLev-v0", max_episode_steps=10)  # TimeLimit, OrderEnforcing, PassiveEnvChecker
    batched = gym.make_vec("MagLev-v0", num_envs=2, autoreset_mode="NextStep")
    for refused, changed in [(wrappers.NormalizeObservation(single), "observation"),
                             (wrappers.FrameStackObservation(single, 2), "observation"),
                             (wrappers.RescaleAction(single, -1.0, 1.0), "action"),
                             (vector_wrappers.NormalizeObservation(batched), "observation"),
                             (vector_wrappers.RescaleAction(batched, -1.0, 1.0), "action")]:
        with pytest.raises(ValueError, match=f"wrapped in {type(refused).__name__}, which changes the env's {changed}"):
            make_lqr(refused)
    for accepted in (single, wrappers.ClipAction(wrappers.RecordEpisodeStatistics(single)),
                     vector_wrappers.ClipAction(vector_wrappers.NormalizeReward(batched))):
        obs, _ = accepted.reset(seed=0)
        assert np.isfinite(make_lqr(accepted)(obs)).all()
    with pytest.raises(TypeError, match="sync or async vector env of MagLev envs is not one"):
        make_lqr(gym.make_vec("MagLev-v0", num_envs=2, vectorization_mode="sync"))
