"""Trains the tiny model of test_train.py; run under torchrun or as a plain process."""
import sys

import torch

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _tiny import tiny_data, tiny_loss, tiny_model  # noqa: E402

from ttlib.train import TrainConfig, fit  # noqa: E402

if __name__ == "__main__":
    out = sys.argv[1]
    torch.set_num_threads(1)
    model = tiny_model()
    res = fit(model, tiny_loss, tiny_data(), TrainConfig(steps=8, batch_size=16, lr=1e-2, seed=3,
                                                         bf16=False, progress=False))
    rank = torch.distributed.get_rank() if torch.distributed.is_initialized() else 0
    torch.save({k: v.clone() for k, v in res.model.state_dict().items()}, f"{out}/rank{rank}.pt")
    if torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()
