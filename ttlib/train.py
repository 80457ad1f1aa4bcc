"""One training loop for every model of the course.

``fit(model, loss_fn, data, TrainConfig(...), run_dir=...)`` trains with AdamW, shows a progress bar,
logs the loss of every step, and (given ``run_dir``) writes an atomic, resumable checkpoint with a
provenance JSON beside it. Run it as a plain process, or under ``torchrun --nproc_per_node=N``:
then every rank takes its share of each global batch and DistributedDataParallel averages the
gradients (gloo on CPU, nccl on GPU), so N ranks take the same steps as one process would.

Reproducible by construction: the batch of step ``s`` and every random draw inside ``loss_fn`` come
from generators seeded with ``(seed, s, rank)``, so a run resumed from a checkpoint takes exactly
the steps the uninterrupted run would have taken.

Checkpoints hold tensors and plain data only and load with ``torch.load(weights_only=True)``:
opening one never runs code.
"""
from __future__ import annotations

import contextlib
import copy
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import torch
from torch import nn

from . import config as ttconfig

CHECKPOINT_FORMAT = "ttlib-checkpoint-1"

__all__ = ["TrainConfig", "TrainResult", "fit", "load_checkpoint", "save_checkpoint",
           "write_provenance", "update_metrics", "autocast_context", "git_commit"]


@dataclass
class TrainConfig:
    """How to train. ``batch_size`` is the global batch (split over ranks under torchrun)."""
    steps: int
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 0.0
    betas: tuple = (0.9, 0.999)
    warmup_steps: int = 0
    schedule: str = "constant"          # "constant" after warm-up (as SVD fine-tuning) or "cosine"
    schedule_steps: int | None = None   # the steps the cosine spans (None: steps); more: stop part-way down
    grad_clip: float | None = None
    ema_decay: float | None = None      # keep an exponential moving average of the weights
    seed: int = 0
    bf16: bool | str = "auto"           # "auto": bf16 autocast where the CPU has AMX / AVX512-BF16
    log_every: int = 10
    ckpt_every: int = 0                 # 0: only at the end
    desc: str = "train"
    progress: bool = True

    def __post_init__(self):
        if self.steps < 0:
            raise ValueError(f"steps must be >= 0, got {self.steps}")
        if self.batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {self.batch_size}")
        if self.schedule_steps is not None and self.schedule_steps < self.steps:
            raise ValueError(f"schedule_steps ({self.schedule_steps}) must be >= steps ({self.steps})")
        if self.schedule not in ("constant", "cosine"):
            raise ValueError(f"schedule must be 'constant' or 'cosine', got {self.schedule!r}")
        if self.bf16 not in (True, False, "auto"):
            raise ValueError(f"bf16 must be True, False or 'auto', got {self.bf16!r}")


@dataclass
class TrainResult:
    model: nn.Module
    losses: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)   # name -> list of logged values
    wall_time_s: float = 0.0
    checkpoint: Path | None = None
    ema_model: nn.Module | None = None
    steps_done: int = 0
    resumed_from: int = 0

    def plot(self, ax=None, smooth: int = 20, title: str | None = None):
        """The loss curve (log y), raw and smoothed."""
        import matplotlib.pyplot as plt
        import numpy as np

        if ax is None:
            _, ax = plt.subplots(figsize=(5, 3))
        y = np.asarray(self.losses, dtype=float)
        ax.plot(y, alpha=0.3, lw=0.8, label="loss")
        if len(y) > smooth > 1:
            k = np.ones(smooth) / smooth
            ax.plot(np.arange(smooth - 1, len(y)), np.convolve(y, k, mode="valid"), lw=1.5,
                    label=f"mean of {smooth}")
        ax.set_yscale("log")
        ax.set_xlabel("step")
        ax.set_ylabel("loss")
        ax.set_title(title or "training loss")
        ax.legend()
        return ax


# ------------------------------------------------------------------------------------------------
# Distributed helpers: a no-op in a plain process.

def _dist_info() -> tuple[int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    return rank, world


def _init_distributed(device: torch.device) -> tuple[int, int]:
    rank, world = _dist_info()
    if world > 1:
        import torch.distributed as dist

        if not dist.is_initialized():
            dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
        rank, world = dist.get_rank(), dist.get_world_size()
    return rank, world


def uses_bf16(device: torch.device | str = "cpu", bf16: bool | str = "auto") -> bool:
    """Whether training runs under bf16 autocast: True, or "auto" on CUDA or an AMX / AVX512-BF16 CPU."""
    device = torch.device(device)
    return bf16 is True or (bf16 == "auto" and (device.type == "cuda" or ttconfig.bf16_supported()))


def autocast_context(device: torch.device | str = "cpu", bf16: bool | str = "auto"):
    """bf16 autocast where it pays (AMX CPUs, CUDA), else a plain context (fp32)."""
    device = torch.device(device)
    if not uses_bf16(device, bf16):
        return contextlib.nullcontext()
    return torch.autocast(device.type, dtype=torch.bfloat16)


def git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ttconfig.REPO_ROOT, capture_output=True,
                             text=True, timeout=5)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


# ------------------------------------------------------------------------------------------------
# Batches: the same global batch for a given (seed, step), split over ranks.

def _step_generator(seed: int, step: int, rank: int = 0) -> torch.Generator:
    g = torch.Generator()
    g.manual_seed((seed * 1_000_003 + step * 7919 + rank * 104_729) % (2**63 - 1))
    return g


def _collate(items: list):
    first = items[0]
    if isinstance(first, torch.Tensor):
        return torch.stack(items)
    if isinstance(first, (int, float)):
        return torch.tensor(items)
    if isinstance(first, dict):
        return {k: _collate([it[k] for it in items]) for k in first}
    if isinstance(first, (tuple, list)):
        return type(first)(_collate(list(z)) for z in zip(*items))
    try:
        import numpy as np

        if isinstance(first, np.ndarray):
            return torch.from_numpy(np.stack(items))
    except ImportError:
        pass
    return items  # strings and other plain data stay a list


def _make_batch_fn(data, cfg: TrainConfig, rank: int, world: int) -> Callable[[int], Any]:
    if cfg.batch_size % world:
        raise ValueError(f"batch_size {cfg.batch_size} must divide evenly over {world} ranks")
    if isinstance(data, torch.Tensor):
        data = (data,)
    if isinstance(data, tuple):
        n = len(data[0])
        if any(len(t) != n for t in data):
            raise ValueError("the tensors of a data tuple must have the same first dimension")

        def batch(step):
            idx = torch.randint(0, n, (cfg.batch_size,), generator=_step_generator(cfg.seed, step))
            idx = idx[rank::world]
            out = tuple(t[idx] for t in data)
            return out if len(out) > 1 else out[0]
        return batch
    if hasattr(data, "__getitem__") and hasattr(data, "__len__"):
        n = len(data)
        if n == 0:
            raise ValueError("the dataset is empty")

        def batch(step):
            idx = torch.randint(0, n, (cfg.batch_size,), generator=_step_generator(cfg.seed, step))
            return _collate([data[int(i)] for i in idx[rank::world]])
        return batch
    if callable(data):
        def batch(step):
            # Draw the whole global batch, keep this rank's share: the same data for any world size.
            full = data(cfg.batch_size, _step_generator(cfg.seed, step))
            return _shard(full, rank, world)
        return batch
    raise TypeError("data must be a Dataset, a tensor or tuple of tensors, or a callable "
                    "sample(batch_size, generator)")


def _shard(batch, rank, world):
    if world == 1:
        return batch
    if isinstance(batch, torch.Tensor):
        return batch[rank::world]
    if isinstance(batch, dict):
        return {k: _shard(v, rank, world) for k, v in batch.items()}
    if isinstance(batch, (tuple, list)):
        return type(batch)(_shard(v, rank, world) for v in batch)
    return batch


def _lr_factor(step: int, cfg: TrainConfig) -> float:
    if cfg.warmup_steps and step < cfg.warmup_steps:
        return (step + 1) / cfg.warmup_steps
    if cfg.schedule == "cosine":
        span = max(1, (cfg.schedule_steps or cfg.steps) - cfg.warmup_steps)
        t = min(1.0, (step - cfg.warmup_steps) / span)
        return 0.5 * (1 + math.cos(math.pi * t))
    return 1.0


# ------------------------------------------------------------------------------------------------
# Checkpoints

def _plain(x):
    """Config values as JSON-able plain data (tuples become lists)."""
    return json.loads(json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def save_checkpoint(path: str | Path, payload: dict) -> Path:
    """Write ``payload`` atomically: to a temporary name, then renamed over the target."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def write_provenance(ckpt_path: str | Path, *, config: dict | None, train_config: dict | None,
                     wall_time_s: float, step: int, metrics: dict | None = None,
                     command: list | None = None) -> Path:
    """The JSON beside a checkpoint: command, config, git commit, wall time, metrics."""
    ckpt_path = Path(ckpt_path)
    jpath = ckpt_path.with_suffix(".json")
    old = {}
    if jpath.exists():
        with contextlib.suppress(ValueError):
            old = json.loads(jpath.read_text())
    info = {
        "checkpoint": ckpt_path.name,
        "command": command or [Path(sys.argv[0]).name] + sys.argv[1:],
        "config": _plain(config or {}),
        "train_config": _plain(train_config or {}),
        "git_commit": git_commit(),
        "profile": ttconfig.profile_name(),
        "torch": torch.__version__,
        "step": step,
        "wall_time_s": round(wall_time_s, 2),
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "metrics": {**old.get("metrics", {}), **_plain(metrics or {})},
    }
    tmp = jpath.with_name(jpath.name + f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, jpath)
    return jpath


def update_metrics(ckpt_path: str | Path, metrics: dict) -> Path:
    """Add measured metrics to a checkpoint's provenance JSON."""
    jpath = Path(ckpt_path).with_suffix(".json")
    if not jpath.exists():
        raise FileNotFoundError(f"no provenance JSON beside {ckpt_path}")
    info = json.loads(jpath.read_text())
    info.setdefault("metrics", {}).update(_plain(metrics))
    tmp = jpath.with_name(jpath.name + ".tmp")
    tmp.write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, jpath)
    return jpath


def _config_differences(stored: Any, expected: Any, path: str = "") -> list[str]:
    if isinstance(stored, dict) and isinstance(expected, dict):
        out = []
        for k in sorted(set(stored) | set(expected)):
            p = f"{path}.{k}" if path else str(k)
            if k not in stored:
                out.append(f"{p}: missing in the checkpoint (expected {expected[k]!r})")
            elif k not in expected:
                out.append(f"{p}: the checkpoint has {stored[k]!r}, not in the expected config")
            else:
                out += _config_differences(stored[k], expected[k], p)
        return out
    return [] if stored == expected else [f"{path}: checkpoint has {stored!r}, expected {expected!r}"]


def load_checkpoint(path: str | Path, model: nn.Module | None = None, expect_config: dict | None = None,
                    use_ema: bool = True, map_location: str = "cpu") -> dict:
    """Load a checkpoint safely (``weights_only=True``); check its config; fill ``model`` if given.

    With ``use_ema`` and an EMA in the checkpoint, the model gets the averaged weights.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    ckpt = torch.load(path, map_location=map_location, weights_only=True)
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a ttlib checkpoint (format {CHECKPOINT_FORMAT})")
    if expect_config is not None:
        diffs = _config_differences(ckpt.get("config", {}), _plain(expect_config))
        if diffs:
            raise ValueError(f"checkpoint {path} was made with another configuration:\n  "
                             + "\n  ".join(diffs[:12]))
    if model is not None:
        state = ckpt["ema"] if (use_ema and ckpt.get("ema") is not None) else ckpt["model"]
        model.load_state_dict(state)
    return ckpt


# ------------------------------------------------------------------------------------------------

def _unwrap(model):
    return model.module if hasattr(model, "module") else model


def fit(model: nn.Module, loss_fn: Callable, data, cfg: TrainConfig, run_dir: str | Path | None = None,
        config: dict | None = None, device: str | torch.device | None = None,
        on_log: Callable[[int, float], None] | None = None) -> TrainResult:
    """Train ``model`` for ``cfg.steps`` steps of ``loss_fn(model, batch)``; see the module docstring."""
    from tqdm.auto import tqdm

    device = torch.device(device or ("cuda" if ttconfig.profile().device == "cuda"
                                     and torch.cuda.is_available() else "cpu"))
    rank, world = _init_distributed(device)
    ttconfig.seed_everything(cfg.seed)
    model.to(device)
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=cfg.lr,
                            betas=tuple(cfg.betas), weight_decay=cfg.weight_decay)
    ema = None
    if cfg.ema_decay is not None:
        ema = copy.deepcopy(model).eval().requires_grad_(False)

    ckpt_path = Path(run_dir) / "checkpoint.pt" if run_dir is not None else None
    start, losses, metrics, prior_wall = 0, [], {}, 0.0
    if ckpt_path is not None and ckpt_path.exists():
        ckpt = load_checkpoint(ckpt_path, expect_config=config)
        if ckpt.get("train_config", {}).get("seed") != cfg.seed:
            raise ValueError(f"{ckpt_path} was trained with seed {ckpt['train_config'].get('seed')}, "
                             f"not {cfg.seed}: use another run_dir or the same seed")
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        if ema is not None and ckpt.get("ema") is not None:
            ema.load_state_dict(ckpt["ema"])
        start, losses = int(ckpt["step"]), list(ckpt["losses"])
        metrics, prior_wall = dict(ckpt.get("metrics", {})), float(ckpt.get("wall_time_s", 0.0))

    train_model = model
    if world > 1:
        from torch.nn.parallel import DistributedDataParallel as DDP

        train_model = DDP(model, device_ids=[device.index] if device.type == "cuda" else None)
    make_batch = _make_batch_fn(data, cfg, rank, world)

    def _to_device(b):
        if isinstance(b, torch.Tensor):
            return b.to(device, non_blocking=True)
        if isinstance(b, dict):
            return {k: _to_device(v) for k, v in b.items()}
        if isinstance(b, (tuple, list)):
            return type(b)(_to_device(v) for v in b)
        return b

    def _checkpoint(step, wall):
        if ckpt_path is None or rank != 0:
            return
        payload = {
            "format": CHECKPOINT_FORMAT, "step": step, "model": _unwrap(model).state_dict(),
            "optimizer": opt.state_dict(), "ema": ema.state_dict() if ema is not None else None,
            "losses": losses, "metrics": metrics, "config": _plain(config or {}),
            "train_config": _plain(asdict(cfg)), "wall_time_s": wall,
        }
        save_checkpoint(ckpt_path, payload)
        # "auto" resolves per machine: say what this run actually used (a checkpoint can be resumed elsewhere)
        write_provenance(ckpt_path, config=config, train_config=asdict(cfg), wall_time_s=wall, step=step,
                         metrics={"bf16_autocast": uses_bf16(device, cfg.bf16)})

    t0 = time.perf_counter()
    model.train()
    bar = tqdm(total=cfg.steps, initial=start, desc=cfg.desc, disable=not cfg.progress or rank != 0,
               dynamic_ncols=True, leave=True)
    amp = autocast_context(device, cfg.bf16)
    for step in range(start, cfg.steps):
        for group in opt.param_groups:
            group["lr"] = cfg.lr * _lr_factor(step, cfg)
        batch = _to_device(make_batch(step))
        # Every random draw inside loss_fn (noise levels, dropout) depends on (seed, step, rank) only.
        torch.manual_seed((cfg.seed * 1_000_003 + step * 7919 + rank * 104_729 + 1) % (2**63 - 1))
        with amp:
            out = loss_fn(train_model, batch)
        loss, extra = (out if isinstance(out, tuple) else (out, {}))
        if not torch.isfinite(loss):
            bar.close()
            raise FloatingPointError(f"loss is {loss.item()} at step {step}: lower the learning rate "
                                     "or check the data")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
        if ema is not None:
            with torch.no_grad():
                for pe, pm in zip(ema.parameters(), model.parameters()):
                    pe.lerp_(pm.detach(), 1 - cfg.ema_decay)
                for be, bm in zip(ema.buffers(), model.buffers()):
                    be.copy_(bm)
        value = loss.detach().float()
        if world > 1:
            import torch.distributed as dist

            dist.all_reduce(value)
            value /= world
        losses.append(float(value))
        for k, v in extra.items():
            metrics.setdefault(k, []).append(float(v))
        if (step + 1) % max(1, cfg.log_every) == 0 or step + 1 == cfg.steps:
            recent = losses[-max(1, cfg.log_every):]
            shown = {k: f"{sum(v[-len(recent):]) / len(v[-len(recent):]):.4g}" for k, v in metrics.items()
                     if k.endswith("_loss")}     # a second task's loss beside the total
            bar.set_postfix(loss=f"{sum(recent) / len(recent):.4g}", **shown)
            if on_log is not None and rank == 0:
                on_log(step + 1, sum(recent) / len(recent))
        bar.update(1)
        if cfg.ckpt_every and (step + 1) % cfg.ckpt_every == 0 and step + 1 < cfg.steps:
            _checkpoint(step + 1, prior_wall + time.perf_counter() - t0)
    bar.close()
    wall = prior_wall + time.perf_counter() - t0
    if cfg.steps > start or (ckpt_path is not None and not ckpt_path.exists()):
        _checkpoint(cfg.steps, wall)
    model.eval()
    return TrainResult(model=_unwrap(model), losses=losses, metrics=metrics, wall_time_s=wall,
                       checkpoint=ckpt_path if (ckpt_path is not None and rank == 0) else None,
                       ema_model=ema, steps_done=cfg.steps, resumed_from=start)
