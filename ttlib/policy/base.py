"""What DiVA and the ACT baselines share: the action and pose normalisers, the masked L1 loss,
input checks, `predict_chunk` (back to the simulator's units) and the shape trace for the notebook.
"""
from __future__ import annotations

import torch
from torch import nn

from .inputs import check_shape
from .normalizer import ActionNormalizer
from .settings import PolicyConfig

POSE_MIN_STD = 1e-2


def masked_l1(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """Mean |pred - target| over the valid steps of each chunk (mask [B, k], True = a real action)."""
    err = (pred - target).abs()
    if mask is None:
        return err.mean()
    m = mask.to(err.dtype)[..., None]
    return (err * m).sum() / (m.sum() * err.shape[-1]).clamp_min(1.0)


def _dimension_weights(name: str, weights, dims: int) -> torch.Tensor | None:
    if weights is None:
        return None
    w = torch.as_tensor(weights, dtype=torch.float32)
    if w.shape != (dims,) or not bool(torch.isfinite(w).all()) or bool((w < 0).any()):
        raise ValueError(f"{name} must be {dims} finite numbers >= 0, got {weights}")
    return w


def policy_loss(model, batch: dict, action_weights=None, l2_weights=None,
                grasp_yaw_weight: float = 0.0) -> tuple[torch.Tensor, dict]:
    """L1 between predicted and demonstrated (normalised) actions; padded steps are ignored.

    `model` may be wrapped (DistributedDataParallel): the forward pass goes through the wrapper.
    `action_weights` (7 numbers, default all 1) weighs each action dimension's L1 error;
    `l2_weights` (7 numbers) adds ``w * (pred - target)**2`` per dimension. L1 drives a prediction
    to the *median* of what the policy cannot tell apart: for an action that is zero in most
    samples (the gripper's turn to a cube's yaw: ~4% of the recorded steps) it stays exactly 0 until the images
    separate the turning samples from the rest, so the features that would separate them get no
    pull. A squared error pulls towards the *mean*, which weak evidence already moves. The logged
    ``l1`` is always the plain mean, so runs with and without weights compare.

    `grasp_yaw_weight` > 0 adds that weight times the squared error of a policy's grasp-yaw head
    (``grasp_yaw_head``) against the batch's ``grasp_yaw`` labels, logged as ``grasp_yaw``.
    """
    net = model.module if hasattr(model, "module") else model
    pred = model(*net.batch_inputs(batch))
    target = net.action_norm.normalize(batch["actions"].float())
    varying = net.varying_actions()
    w1 = _dimension_weights("action_weights", action_weights, varying.numel())
    w2 = _dimension_weights("l2_weights", l2_weights, varying.numel())
    if not bool(varying.all()):   # leave out the dimensions the demos hold constant
        pred, target = pred[..., varying], target[..., varying]
        w1, w2 = (None if w is None else w[varying] for w in (w1, w2))
    mask = batch.get("action_mask")
    pred = pred.float()
    plain = masked_l1(pred, target, mask)
    loss = plain if w1 is None else masked_l1(pred * w1, target * w1, mask)
    if w2 is not None:
        loss = loss + masked_l1((pred - target).square() * w2, torch.zeros_like(target), mask)
    logs = {"l1": float(plain.detach())}
    if grasp_yaw_weight:
        if getattr(net, "last_grasp_yaw", None) is None or "grasp_yaw" not in batch:
            raise ValueError("grasp_yaw_weight needs a policy with grasp_yaw_head=True and batches with "
                             "grasp_yaw labels (PolicyDataset.grasp_yaw_labels = True)")
        valid = batch["grasp_yaw_mask"].float()
        err = (net.last_grasp_yaw.float() - batch["grasp_yaw"].float()).square().sum(-1)
        yaw_err = (err * valid).sum() / valid.sum().clamp_min(1.0)
        loss = loss + grasp_yaw_weight * yaw_err
        logs["grasp_yaw"] = float(yaw_err.detach())
    return loss, logs


class PolicyBase(nn.Module):
    """What DiVA and the ACT baselines share: normalisers, the loss, chunk prediction, shape tracing."""

    def _setup_common(self, cfg: PolicyConfig):
        self.config = cfg
        self.action_norm = ActionNormalizer(cfg.action_dim)
        # Poses are rescaled the same way, with a floor of a centimetre / about a degree: the demos
        # never tilt the gripper, and a floor of 1e-4 blew a closed-loop tilt up into 1,000s of std;
        # the components that never varied are held at their training value (see normalizer.py).
        self.pose_norm = ActionNormalizer(cfg.state_dim, min_std=POSE_MIN_STD, hold_constant=True)
        self.last_grasp_yaw: torch.Tensor | None = None        # the head's output of the last forward
        self._trace: list | None = None

    def _add_grasp_yaw_head(self, cfg: PolicyConfig) -> None:
        """With ``grasp_yaw_head``, the head: (cos 4 yaw, sin 4 yaw) of the block to pick, from the
        encoder's output. Built last in a policy's ``__init__``, so the parameters keep the order a
        checkpoint's optimizer state was saved in, and the other layers their seeded start."""
        if cfg.grasp_yaw_head:
            self.grasp_yaw = nn.Sequential(nn.Linear(cfg.dim, cfg.dim), nn.GELU(), nn.Linear(cfg.dim, 2))

    def _predict_grasp_yaw(self, memory: torch.Tensor, keep: torch.Tensor | None = None) -> None:
        """With a grasp-yaw head, its output from the mean of the encoder's tokens (B, T, dim; ``keep``
        (B, T) True for the real ones, not padding), kept for the loss and `predicted_grasp_yaw`."""
        if not self.config.grasp_yaw_head:
            return
        if keep is None:
            pooled = memory.mean(1)
        else:
            w = keep.to(memory.dtype)[..., None]
            pooled = (memory * w).sum(1) / w.sum(1).clamp_min(1.0)
        self.last_grasp_yaw = self._note("grasp yaw (cos 4y, sin 4y)", self.grasp_yaw(pooled))

    @staticmethod
    def encode_once_per_group(encode, x: torch.Tensor, group: torch.Tensor | None) -> torch.Tensor:
        """``encode(x)``, with the samples that share a ``group`` (B,) number (the same plan, the same
        gesture image) encoded once and the result shared."""
        if group is None:
            return encode(x)
        _, inverse = torch.unique(group, return_inverse=True)
        B = x.shape[0]
        first = torch.full((int(inverse.max()) + 1,), B, dtype=torch.long, device=inverse.device)
        first = first.scatter_reduce(0, inverse, torch.arange(B, device=inverse.device), "amin")
        return encode(x[first])[inverse]

    def predicted_grasp_yaw(self) -> torch.Tensor:
        """(B,) the grasp yaw (radians, in (-pi/4, pi/4]) the head gave in the last forward pass."""
        if self.last_grasp_yaw is None:
            raise ValueError("no grasp yaw yet: the config needs grasp_yaw_head=True and a forward pass")
        c, s = self.last_grasp_yaw.float().unbind(-1)
        return torch.atan2(s, c) / 4

    def fit_normalizers(self, actions: torch.Tensor, poses: torch.Tensor) -> None:
        """Set the action and pose mean/std from the training data (before training)."""
        self.action_norm.fit(actions)
        self.pose_norm.fit(poses)

    def varying_actions(self) -> torch.Tensor:
        """(action_dim,) bool: the dimensions the loss trains (std at least constant_action_std)."""
        return self.action_norm.std >= self.config.constant_action_std

    def _note(self, name: str, x: torch.Tensor) -> torch.Tensor:
        if self._trace is not None:
            self._trace.append((name, tuple(x.shape)))
        return x

    def _check_obs(self, obs_image, ee_pose):
        H, W = self.config.image_hw
        check_shape("obs_image", obs_image, (None, 3, H, W))
        check_shape("ee_pose", ee_pose, (None, self.config.state_dim),
                    " (end-effector xyz + quaternion xyzw" +
                    (", then the fingers' opening" if self.config.gripper_state else "") +
                    (", then the xyz move since the last query" if self.config.velocity_state else "") +
                    ": see ttlib.policy.inputs.robot_state)")
        if ee_pose.shape[0] != obs_image.shape[0]:
            raise ValueError(f"ee_pose has batch {ee_pose.shape[0]} but obs_image has {obs_image.shape[0]}")

    def batch_inputs(self, batch: dict) -> tuple:
        """The forward() arguments found in a training batch (a dict from PolicyDataset)."""
        raise NotImplementedError

    def forward_batch(self, batch: dict) -> torch.Tensor:
        return self(*self.batch_inputs(batch))

    def loss(self, batch: dict) -> tuple[torch.Tensor, dict]:
        return policy_loss(self, batch)

    @torch.no_grad()
    def predict_chunk(self, *args, **kwargs) -> torch.Tensor:
        """The next k actions in the simulator's units (B, k, 7), in eval mode."""
        was_training = self.training
        self.eval()
        try:
            actions = self.action_norm.unnormalize(self.forward(*args, **kwargs))
            # a dimension the loss never trained is held at the demos' mean
            return torch.where(self.varying_actions(), actions, self.action_norm.mean)
        finally:
            self.train(was_training)
