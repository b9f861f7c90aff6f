"""RLlib PPO trains on the registered env ids with no glue beyond ``tune.register_env``.

The configurations of docs/tutorials/rllib.md with a tiny budget: the env is built by one
remote env runner (a Ray worker process, as on a cluster), from the ``acslam_gym:`` form of
the env id, which makes Gymnasium import the package (and so register the ids) in that
process. The Dict observations go through RLlib's documented ``FlattenObservations``
env-to-module connector; the frontier-choice env's default ``invalid_action="first"`` maps a
masked slot to a valid one, so RLlib's plain (unmasked) PPO can sample any of the K slots.
"""

import os
import signal
import sys

import pytest

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # local instance: loopback
ray = pytest.importorskip("ray")
pytest.importorskip("ray.rllib")

import gymnasium as gym  # noqa: E402
from ray.rllib.algorithms.ppo import PPOConfig  # noqa: E402
from ray.rllib.connectors.env_to_module import FlattenObservations  # noqa: E402
from ray.tune import register_env  # noqa: E402

pytestmark = pytest.mark.slow

#: The tutorial's env_config of each env id.
ENV_CONFIG = {
    "ACSLAMExplore-v0": {"map": "procedural"},
    "ACSLAMFrontierChoice-v0": {"map": "procedural", "invalid_action_penalty": 0.1},
}


@pytest.fixture(scope="module")
def local_ray():
    # The env creators below travel by value, as those of a user's script (``__main__``)
    # do: Ray's workers cannot import test modules.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    old = signal.getsignal(signal.SIGTERM)  # ray.init installs its own handler
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()
    signal.signal(signal.SIGTERM, old)
    ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


@pytest.mark.parametrize("env_id", list(ENV_CONFIG))
def test_rllib_ppo_trains_one_iteration(local_ray, env_id):
    register_env(env_id, lambda cfg: gym.make(f"acslam_gym:{env_id}", **cfg))  # the glue
    config = (
        PPOConfig()
        .environment(env_id, env_config=ENV_CONFIG[env_id])
        .env_runners(num_env_runners=1, rollout_fragment_length=64,
                     env_to_module_connector=lambda env, spaces=None, device=None:
                         FlattenObservations())
        .training(train_batch_size_per_learner=64, minibatch_size=32, num_epochs=1)
        .rl_module(model_config={"fcnet_hiddens": [32]})
        .debugging(seed=0)
    )
    algo = config.build_algo()
    try:
        assert algo.env_runner_group.num_remote_env_runners() == 1  # sampled off the driver
        result = algo.train()
    finally:
        algo.stop()
    assert result["training_iteration"] == 1
    assert result["env_runners"]["num_env_steps_sampled"] == 64
    learner = result["learners"]["default_policy"]
    assert learner["num_module_steps_trained"] > 0
    assert all(v == v for v in (learner["policy_loss"], learner["vf_loss"]))  # no NaN
