"""SAC training of the cross-hand policy (recipes in `recipes/train/`)."""

from crossgrasp.training.config import TrainConfig, load_train_config
from crossgrasp.training.env import make_grasp_env, make_train_env
from crossgrasp.training.trainer import Trainer, stored_keys

__all__ = ["TrainConfig", "Trainer", "load_train_config", "make_grasp_env", "make_train_env", "stored_keys"]
