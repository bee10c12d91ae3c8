"""The criteria reward ranks the trajectories the way the pass criteria do, on every bundled scenario.

The paper's stack (which passes every scenario) must score above standing still everywhere, and
above blind cruising wherever blind cruising fails the criteria (the six actor scenarios: a
contact, or no deceleration at the 2 m gap). On ``route`` and ``coverage`` blind cruising passes
the criteria too (no actor crosses its path) and scores 3-9% above the stack: it holds the cruise
speed through the turns, where the stack slows to 2 km/h (Table 4), and it tracks the task's
route exactly, where the stack drives its own plan; there the test asks only that both score
far above standing.
"""

import gymnasium as gym
import numpy as np
import pytest

import greenspray_env  # noqa: F401  (registers the ids)
from baselines.blind import BlindCruise
from planners.stack import PaperStack

ACTOR_SCENARIOS = (
    "GreenSpray/LateralCrossing-v0",
    "GreenSpray/ForwardBraking-v0",
    "GreenSpray/Codirectional-v0",
    "GreenSpray/Oncoming-v0",
    "GreenSpray/OperatorFollowing-v0",
    "GreenSpray/LeaderAgv-v0",
)


class Stand:
    def reset(self, obs, info):
        pass

    def act(self, obs, info):
        return np.array([-1.0, 0.0], np.float32)


def episode_return(env_id: str, policy, seed: int) -> float:
    env = gym.make(env_id, reward_mode="criteria")
    obs, info = env.reset(seed=seed)
    policy.reset(obs, info)
    total = 0.0
    while True:
        obs, r, term, trunc, info = env.step(policy.act(obs, info))
        total += r
        if term or trunc:
            return total


@pytest.mark.parametrize("env_id", ACTOR_SCENARIOS)
def test_stack_scores_above_blind_and_standing(env_id):
    for seed in (0,):
        stack = episode_return(env_id, PaperStack(), seed)
        blind = episode_return(env_id, BlindCruise(), seed)
        stand = episode_return(env_id, Stand(), seed)
        assert stack > blind, (env_id, seed, stack, blind)
        assert stack > stand, (env_id, seed, stack, stand)
        assert stack > 0 > blind  # blind cruising ends in a contact (-50) on seed 0 of each


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ACTOR_SCENARIOS)
def test_stack_scores_above_blind_on_more_seeds(env_id):
    # lateral-crossing seed 1: blind cruising misses the person (no contact) but does not slow down;
    # the shaped reward ranked it above the stack (+16.79 against +16.14), the criteria reward does not
    for seed in (1, 2):
        assert episode_return(env_id, PaperStack(), seed) > episode_return(env_id, BlindCruise(), seed)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["GreenSpray/Route-v0", "GreenSpray/Coverage-v0"])
def test_route_and_coverage_score_far_above_standing(env_id):
    stack = episode_return(env_id, PaperStack(), 0)
    blind = episode_return(env_id, BlindCruise(), 0)
    stand = episode_return(env_id, Stand(), 0)
    assert stack > 0.85 * blind > 0 > stand
