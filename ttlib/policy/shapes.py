"""A table of the tensor shapes inside a policy, for the notebook to show what each stage makes."""
from __future__ import annotations

import torch


def describe_shapes(model, batch: dict) -> list[tuple[str, tuple]]:
    """Run one forward pass on `batch` and list (stage name, shape) in the order they happen,
    starting with the inputs the model reads."""
    inputs = ("obs_image", "ee_pose", "goal_frames", "text_tokens", "gesture_image")
    model._trace = [(f"input {k}", tuple(batch[k].shape)) for k in inputs if batch.get(k) is not None
                    and k in _uses(model)]
    try:
        with torch.no_grad():
            model.forward_batch(batch)
        return list(model._trace)
    finally:
        model._trace = None


def _uses(model) -> set:
    kind = model.config.kind
    return {"obs_image", "ee_pose"} | {"diva": {"goal_frames"}, "act_vl": {"text_tokens"},
                                       "act_vlg": {"text_tokens", "gesture_image"}}.get(kind, set())


def count_parameters(model: torch.nn.Module) -> int:
    """Trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
