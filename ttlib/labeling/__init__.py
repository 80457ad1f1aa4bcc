"""ttlib.labeling: recover the two gesture points from a video and its gripper signal.

The paper's "Automatic Gesture Labeling on Real Data": key frames from the gripper command, a
gripper detector at those frames, the released object tracked until it rests, filters that reject
what cannot be trusted. The simulator's recorded points measure how well it works
(:mod:`ttlib.labeling.evaluate`, ``python -m ttlib bench labeling``).
"""
from ttlib.labeling.keyframes import KeyFrameError, KeyFrames, key_frames
from ttlib.labeling.pipeline import (Label, LabelFilters, auto_gesture, auto_labelled, default_filters,
                                     label_episode)

__all__ = ["KeyFrameError", "KeyFrames", "key_frames", "Label", "LabelFilters", "label_episode",
           "auto_gesture", "auto_labelled", "default_filters"]
