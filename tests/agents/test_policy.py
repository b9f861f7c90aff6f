"""acslam_gym.agents.policy.Policy: the SB3-style predict on top of act, and its episode_start
reset."""

from __future__ import annotations

import numpy as np
from acslam_gym.agents.policy import Policy


class _Counter(Policy):
    """Acts with the number of steps since its last reset."""

    def __init__(self) -> None:
        self.resets = 0
        self.steps = 0

    def reset(self) -> None:
        self.resets += 1
        self.steps = 0

    def act(self, observation, deterministic=True):
        self.steps += 1
        return np.array([self.steps])


def test_predict_passes_state_and_resets_on_episode_start():
    p = _Counter()
    assert p.predict({}, state="s")[1] == "s"
    assert p.predict({})[0][0] == 2 and p.resets == 0
    for start in (True, np.array([True]), np.array([False, True])):
        action, _ = p.predict({}, episode_start=start)
        assert action[0] == 1  # reset first, then one step
    assert p.resets == 3
    for start in (False, np.array([False]), np.array([False, False])):
        p.predict({}, episode_start=start)
    assert p.resets == 3 and p.steps == 4
