"""train: learning nodes trained inside behavior trees, and in-house DQN and PPO (Flax + optax).

    from train import NodeLearner, TreeConfig, TreeLearningSetup, SimWorlds, train_tree
    setup = TreeLearningSetup(tree, SimWorlds("skeleton_arena"),
                              {"Fight": NodeLearner(DQNConfig(), reward=my_reward)})
    result = train_tree(setup, jax.random.key(0))          # progress bar, checkpoints

    from train import PPOConfig, make_gymnax, make_train   # flat environments
    trainer = make_train(PPOConfig.cartpole(), *make_gymnax("CartPole-v1"))
    state, metrics = jax.jit(trainer.train)(jax.random.key(0))

Layers (each imports only those before it): `core`, `io`; `envs`; `algos`; `nodes`; `thesis`;
`cli` (docs/architecture.md).
"""

from train.algos.dqn import DQN, DQNConfig
from train.algos.learner import Batch, LearnerState
from train.algos.ppo import PPO, PPOConfig, Rollout
from train.algos.trainer import Trainer, TrainerState, make_train
from train.core import ActionSpec, Transition
from train.envs.batch import EnvBatch, EnvBatchState
from train.envs.contract import FunctionalEnv
from train.envs.gymnax import GymnaxEnv, make_gymnax
from train.envs.worlds import FunctionalWorlds, SimWorlds, WorldEnv
from train.nodes.evaluate import EvalResult, evaluate_tree
from train.nodes.learners import NodeLearner
from train.nodes.rewards import NodeTrace
from train.nodes.trainer import TreeConfig, TreeLearningSetup, TreeTrainResult, train_tree

__all__ = [
    "DQN", "PPO", "ActionSpec", "Batch", "DQNConfig", "EnvBatch", "EnvBatchState", "EvalResult",
    "FunctionalEnv", "FunctionalWorlds", "GymnaxEnv", "LearnerState", "NodeLearner", "NodeTrace",
    "PPOConfig", "Rollout", "SimWorlds", "Trainer", "TrainerState", "Transition", "TreeConfig",
    "TreeLearningSetup", "TreeTrainResult", "WorldEnv", "evaluate_tree", "make_gymnax",
    "make_train", "train_tree",
]
