"""RLlib PPO trains on the registered env ids with no glue beyond ``tune.register_env``.

The Dict observations go through RLlib's documented ``FlattenObservations`` env-to-module
connector; the frontier-choice env's default ``invalid_action="first"`` maps a masked slot
to a valid one, so RLlib's plain (unmasked) PPO can sample any of the K slots. Tiny
configuration: the local env runner, 64 sampled steps, one epoch.
"""

import os
import signal

import pytest

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # local instance: loopback
ray = pytest.importorskip("ray")
pytest.importorskip("ray.rllib")

import gymnasium as gym  # noqa: E402
from ray.rllib.algorithms.ppo import PPOConfig  # noqa: E402
from ray.rllib.connectors.env_to_module import FlattenObservations  # noqa: E402
from ray.tune import register_env  # noqa: E402

import acslam_gym  # noqa: E402, F401

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def local_ray():
    old = signal.getsignal(signal.SIGTERM)  # ray.init installs its own handler
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()
    signal.signal(signal.SIGTERM, old)


def _flatten(env, spaces=None, device=None):
    return FlattenObservations()


@pytest.mark.parametrize("env_id", ["ACSLAMExplore-v0", "ACSLAMFrontierChoice-v0"])
def test_rllib_ppo_trains_one_iteration(local_ray, env_id):
    register_env(env_id, lambda cfg: gym.make(env_id, **cfg))  # the only line of glue
    config = (
        PPOConfig()
        .environment(env_id, env_config={"map": "procedural"})
        .env_runners(num_env_runners=0, rollout_fragment_length=64,
                     env_to_module_connector=_flatten)
        .training(train_batch_size_per_learner=64, minibatch_size=32, num_epochs=1)
        .rl_module(model_config={"fcnet_hiddens": [32]})
        .debugging(seed=0)
    )
    algo = config.build_algo()
    try:
        result = algo.train()
    finally:
        algo.stop()
    assert result["training_iteration"] == 1
    assert result["env_runners"]["num_env_steps_sampled"] == 64
    learner = result["learners"]["default_policy"]
    assert learner["num_module_steps_trained"] > 0
    assert all(map(lambda v: v == v, (learner["policy_loss"], learner["vf_loss"])))  # no NaN
