"""Training of the cross-hand policy from recipes (`recipes/train/`): builders, losses, replay, the loop.

Example:
    >>> # from crossgrasp.training import build_run, load_train_config, train
    >>> # result = train(build_run(load_train_config("train/smoke", ["seed=3"])))
"""

from crossgrasp.training.builders import TrainingRun, build_run, stored_keys
from crossgrasp.training.config import TrainConfig, load_train_config
from crossgrasp.training.env import make_grasp_env, make_train_env
from crossgrasp.training.loop import train

__all__ = [
    "TrainConfig",
    "TrainingRun",
    "build_run",
    "load_train_config",
    "make_grasp_env",
    "make_train_env",
    "stored_keys",
    "train",
]
