"""The sizes of one policy (DiVA or an ACT baseline), as plain data that a checkpoint can store.

`PolicyConfig.from_profile()` reads the `policy` section of the active profile (ttlib.config), so
a notebook never writes a size by hand. The paper's sizes are `PolicyConfig.paper()`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

KINDS = ("diva", "act_v", "act_vl", "act_vlg")
YAW_CONTROLS = ("chunk", "head")


@dataclass
class PolicyConfig:
    kind: str = "diva"                 # diva | act_v (vision) | act_vl (+ language) | act_vlg (+ gesture)
    image_hw: tuple = (64, 96)         # frames the policy sees (the simulator's size)
    chunk: int = 10                    # k: actions predicted (and executed open loop) per query
    num_goals: int = 8                 # N: goal frames from the plan (DiVA only)
    action_dim: int = 7
    pose_dim: int = 7                  # end-effector xyz + quaternion xyzw
    # The robot state the pose token reads: the pose, and with gripper_state the fingers' opening
    # too (metres), as Bridge's 7-D state, which the paper's DiVA reads, carries the gripper. Without
    # it a frame cannot say whether the hand is about to grasp or has just grasped (the fingers are
    # a few pixels), and the policy's gripper and motion errors stay high (notes/LOG.md).
    # False: the checkpoints made before the setting existed.
    gripper_state: bool = False
    # And with velocity_state the hand's move since the policy's previous query (xyz, metres: the
    # pose now minus the pose ``chunk`` steps ago, zero at the start), read from the poses in
    # training and from the runner's previous observation in closed loop. One frame and one pose
    # cannot say where the hand is heading; early checkpoints read it by accident from a
    # quaternion component the pose normaliser amplified, and lost it when that was fixed
    # (notes/LOG.md).
    velocity_state: bool = False
    # Gaussian noise (metres, std) added to that move in training samples only. A clean move lets
    # the policy copy its last motion and ignore every image (measured: with it, shuffling the
    # frames or the plan left the loss unchanged: the "copycat" of causal confusion); a noisy one
    # is a hint it must check against the frames.
    velocity_noise: float = 0.0
    dim: int = 128                     # token width (paper: 512)
    resnet_width: int = 16             # first ResNet stage's channels (paper's ImageNet ResNet: 64)
    resnet_stem_stride: int = 2
    resnet_maxpool: bool = False
    resnet_strides: tuple = (1, 2, 2, 1)
    norm: str = "group"
    tokens: int = 16                   # TokenLearner tokens per image (paper: 16)
    token_hidden: int = 64             # TokenLearner MLP hidden units (paper: 64)
    spatial_pos: bool = True           # add 2D sinusoidal positions to feature maps before pooling
    enc_layers: int = 4                # paper: 4
    dec_layers: int = 7                # paper: 7
    heads: int = 4
    ffn: int = 256
    dropout: float = 0.1
    text_dim: int = 384                # MiniLM token states (ACT + language)
    text_len: int = 24
    # Action dimensions whose std over the training demos is below this (the gripper's roll and
    # pitch: the expert never tilts, std ~5e-5 rad) are left out of the loss and held at their
    # mean: normalised, they are pure noise that took 2 of the loss's 7 shares. 0 keeps every
    # dimension (the checkpoints made before the setting existed).
    constant_action_std: float = 0.0
    # The frame of the predicted translations (ttlib.policy.action_frame): "hand" (the world's own:
    # it turns with the gripper) or "start" (the hand's start pose, which does not turn).
    action_frame: str = "hand"
    # A second output of the policy: the grasp yaw of the block to pick (the hand's yaw, about the
    # world's z, when the expert's fingers first close; cos and sin of 4 x yaw, as a cube looks the
    # same every 90 degrees), read from the encoder's output and trained with a squared error on
    # every sample (phase key ``grasp_yaw_weight``). The turn is ~3% of the recorded actions and DiVA
    # never learned it from them; the yaw is the same label at every step of a demonstration. The
    # ACT baselines may have it too, so that they can be trained with DiVA's recipe.
    grasp_yaw_head: bool = False
    # How the executed chunk turns the hand: "chunk" (the chunk's own turn) or "head" (each step
    # turns towards the grasp yaw the head predicted at the episode's first query, at the expert's
    # rate, as the scripted expert does; needs grasp_yaw_head).
    yaw_control: str = "chunk"

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown policy kind {self.kind!r}; expected one of {KINDS}")
        from .action_frame import check_frame

        check_frame(self.action_frame)
        if self.yaw_control not in YAW_CONTROLS:
            raise ValueError(f"yaw_control must be one of {YAW_CONTROLS}, got {self.yaw_control!r}")
        if self.yaw_control == "head" and not self.grasp_yaw_head:
            raise ValueError("yaw_control='head' needs a grasp-yaw head (grasp_yaw_head=True)")
        self.image_hw = tuple(self.image_hw)
        self.resnet_strides = tuple(self.resnet_strides)

    @property
    def state_dim(self) -> int:
        """Size of the robot-state input (``ee_pose`` in forward): the pose, + 1 with gripper_state,
        + 3 with velocity_state."""
        return self.pose_dim + (1 if self.gripper_state else 0) + (3 if self.velocity_state else 0)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for name in ("gripper_state", "velocity_state", "velocity_noise"):
            if not d[name]:   # stored only when on, so older checkpoints and run folders still match
                del d[name]
        for name, default in (("action_frame", "hand"), ("grasp_yaw_head", False), ("yaw_control", "chunk")):
            if d[name] == default:   # stored only when changed, so older checkpoints still match
                del d[name]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "PolicyConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown PolicyConfig fields {sorted(unknown)}; known: {sorted(names)}")
        return cls(**d)

    @classmethod
    def coerce(cls, config) -> "PolicyConfig":
        """Accept a PolicyConfig, a dict, or None (the active profile's DiVA)."""
        if config is None:
            return cls.from_profile()
        if isinstance(config, cls):
            return config
        if isinstance(config, dict):
            return cls.from_dict(config)
        raise TypeError(f"expected a PolicyConfig or a dict, got {type(config).__name__}")

    @classmethod
    def from_profile(cls, kind: str = "diva", profile_name: str | None = None, **overrides) -> "PolicyConfig":
        """The model sizes of the `policy` section of a profile (training settings are skipped)."""
        from ttlib.config import profile_dict

        prof = profile_dict(profile_name)
        names = {f.name for f in dataclasses.fields(cls)}
        values = {k: v for k, v in prof["policy"].items() if k in names}
        values.setdefault("image_hw", tuple(prof["sim"]["image_hw"]))
        values.update(kind=kind, **overrides)
        return cls(**values)

    @classmethod
    def paper(cls, kind: str = "diva") -> "PolicyConfig":
        """The paper's DiVA: 256 x 384 frames, ImageNet ResNet-18 layout, width 512, N = 25."""
        return cls(kind=kind, image_hw=(256, 384), num_goals=25, dim=512, resnet_width=64,
                   resnet_stem_stride=2, resnet_maxpool=True, resnet_strides=(1, 2, 2, 2),
                   heads=8, ffn=2048, norm="batch")
