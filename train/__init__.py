"""train: in-house DQN and PPO (Flax + optax), whole runs jitted, for environments and trees.

    from train import ppo, make_gymnax
    env, params = make_gymnax("CartPole-v1")
    trainer = ppo.make_train(ppo.PPOConfig.cartpole(), env, params)
    state, metrics = jax.jit(trainer.train)(jax.random.key(0))
"""

from train.dqn import DQNConfig
from train.envs import ActionSpec, EnvBatch, FunctionalEnv, GymnaxEnv, make_gymnax
from train.ppo import PPOConfig, Rollout
from train.types import EnvBatchState, Trainer, TrainerState, Transition

__all__ = [
    "ActionSpec", "DQNConfig", "EnvBatch", "EnvBatchState", "FunctionalEnv", "GymnaxEnv",
    "PPOConfig", "Rollout", "Trainer", "TrainerState", "Transition", "make_gymnax",
]
