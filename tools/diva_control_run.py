"""The control for DiVA's phase 3: the same steps and settings from phase 2, on the clean
demonstrations only (runs/policy/diva_control). Compare its `bench rollouts --checkpoints` result
with the shipped DiVA's to tell how much of phase 3's gain comes from the perturbed demonstrations."""
import torch

from ttlib import config
from ttlib.policy.training import train_policy

torch.set_num_threads(2)
rec = config.profile_dict()["policy"]["recover"]
phase = {k: v for k, v in rec.items() if k != "data"}
res = train_policy("diva", config.RUNS / "data" / "train", run_dir=config.RUNS / "policy" / "diva_control",
                   init=config.RUNS / "policy" / "diva_finetune" / "checkpoint.pt", phase=phase, progress=False)
print("done", res.wall_time_s, sum(res.losses[-100:]) / 100)
