"""Actions in normalised units: each of the 7 dimensions shifted and scaled to mean 0, std 1.

A translation step is millimetres, the gripper command is +-1: without rescaling, an L1 loss would
care only about the gripper. The mean and std come from the training actions and are buffers of the
model, so they are saved in (and restored from) its checkpoint with the weights.

A dimension that barely varies in the demonstrations (the gripper's roll and pitch, two components
of its quaternion) would get a tiny std, and dividing by it would turn a millimetre's drift in
closed loop into thousands of standard deviations. `min_std` is therefore a floor in the data's own
units, applied whenever the std is used: 1e-4 for actions (what the simulator can resolve), 1e-2
for poses (a centimetre, about a degree of a unit quaternion). Measured: with the
pose floor at 1e-4 the shipped DiVA's quaternion inputs reached 1,800 std in closed loop.

The floor alone still lets a tilt through: when a grasp misses and a finger hits the block, the
gripper tilts by ~0.1 and the input reads ~11 std, far outside anything the policy saw (in the
demonstrations those two components never move more than 0.0025). With ``hold_constant`` (the pose
normaliser's setting) a dimension whose std sits at the floor is *held*: it always reads 0, its
training value, because it carried no information in training and in closed loop carries only
disturbances. Measured: the shipped DiVA, same weights, placed 83 of 100 validation
scenes with the hold against 75 without (tools/failure_modes.py: on seeds 1000030:1000080 the
"no grasp" failures fell from 5 to 1).
"""
from __future__ import annotations

import torch
from torch import nn


class ActionNormalizer(nn.Module):
    def __init__(self, dim: int = 7, min_std: float = 1e-4, hold_constant: bool = False):
        super().__init__()
        self.min_std, self.hold_constant = min_std, hold_constant
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    @torch.no_grad()
    def fit(self, actions: torch.Tensor) -> "ActionNormalizer":
        """Set mean and std from training actions [..., dim]; a constant dimension keeps std min_std."""
        a = torch.as_tensor(actions, dtype=torch.float32).reshape(-1, self.mean.numel())
        self.mean.copy_(a.mean(0))
        self.std.copy_(a.std(0, unbiased=False).clamp_min(self.min_std))
        return self

    def normalize(self, actions: torch.Tensor) -> torch.Tensor:
        z = (actions - self.mean) / self.scale
        if self.hold_constant:
            z = torch.where(self.held, torch.zeros_like(z), z)
        return z

    @property
    def held(self) -> torch.Tensor:
        """(dim,) bool: the dimensions that did not vary in training (std at the floor or below)."""
        return self.std <= self.min_std

    def unnormalize(self, actions: torch.Tensor) -> torch.Tensor:
        return actions * self.scale + self.mean

    @property
    def scale(self) -> torch.Tensor:
        """The std with the floor applied (the floor also holds for checkpoints saved before it)."""
        return self.std.clamp_min(self.min_std)
