"""Actions in normalised units: each of the 7 dimensions shifted and scaled to mean 0, std 1.

A translation step is millimetres, the gripper command is +-1: without rescaling, an L1 loss would
care only about the gripper. The mean and std come from the training actions and are buffers of the
model, so they are saved in (and restored from) its checkpoint with the weights.

A dimension that barely varies in the demonstrations (the gripper's roll and pitch, two components
of its quaternion) would get a tiny std, and dividing by it would turn a millimetre's drift in
closed loop into thousands of standard deviations. `min_std` is therefore a floor in the data's own
units, applied whenever the std is used: 1e-4 for actions (what the simulator can resolve), 1e-2
for poses (a centimetre, about a degree of a unit quaternion). Measured in session 4: with the
pose floor at 1e-4 the shipped DiVA's quaternion inputs reached 1,800 std in closed loop.
"""
from __future__ import annotations

import torch
from torch import nn


class ActionNormalizer(nn.Module):
    def __init__(self, dim: int = 7, min_std: float = 1e-4):
        super().__init__()
        self.min_std = min_std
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
        return (actions - self.mean) / self.scale

    def unnormalize(self, actions: torch.Tensor) -> torch.Tensor:
        return actions * self.scale + self.mean

    @property
    def scale(self) -> torch.Tensor:
        """The std with the floor applied (the floor also holds for checkpoints saved before it)."""
        return self.std.clamp_min(self.min_std)
