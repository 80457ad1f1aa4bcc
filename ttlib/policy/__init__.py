"""ttlib.policy: behaviour cloning from video plans (notebook 05).

ResNet-18 (resnet) -> TokenLearner (tokenlearner) -> DiVA (diva), with goal-frame sampling (goals),
the ACT baselines (act), training samples (dataset) and training / loading (training).
"""
from .act import ACT
from .base import masked_l1, policy_loss
from .dataset import PolicyDataset
from .diva import DiVA
from .goals import even_goal_indices, temporal_noise_goal_indices
from .normalizer import ActionNormalizer
from .resnet import ResNet18
from .settings import KINDS, PolicyConfig
from .shapes import count_parameters, describe_shapes
from .tokenlearner import TokenLearner
from .training import load_policy, make_policy, train_policy, validation_l1

__all__ = ["ACT", "ActionNormalizer", "DiVA", "KINDS", "PolicyConfig", "PolicyDataset", "ResNet18",
           "TokenLearner", "count_parameters", "describe_shapes", "even_goal_indices", "load_policy",
           "make_policy", "masked_l1", "policy_loss", "temporal_noise_goal_indices", "train_policy",
           "validation_l1"]
