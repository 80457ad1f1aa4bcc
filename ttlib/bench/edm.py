"""`python -m ttlib bench edm [--json FILE]`: sample quality against network evaluations.

Euler, Heun and stochastic Heun at 18 and 35 steps, twice:

* ``exact_mixture``: the exact denoiser of a ring of 8 Gaussians (no training), so every error left
  is the sampler's own;
* ``trained_toy``: a small MLP trained briefly (ttlib.train.fit) on samples of the same mixture.

For each: nfe (network evaluations), mean_err and std_err (the error in the samples' mean and std,
relative to the data's std, worst coordinate) and sliced_w (sliced 2-Wasserstein distance to a
reference sample four times as large). Every sampler starts from the same noise, so differences
between samplers are not Monte-Carlo luck.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch

from ttlib import config
from ttlib.bench import write_json
from ttlib.diffusion import (EDMLoss, Precond, SlicedWasserstein, ToyMLP, euler_sample, heun_sample,
                             karras_sigmas, moment_errors, ring_mixture)
from ttlib.diffusion.samplers import EDM_CHURN_WINDOW

# name -> (sampler, steps, extra arguments). Churn: EDM's window [0.05, 50] with a mild S_churn.
CHURN = {"s_churn": 3.0, **EDM_CHURN_WINDOW}
SAMPLERS = {
    "euler_18": (euler_sample, 18, {}),
    "heun_18": (heun_sample, 18, {}),
    "heun_churn_18": (heun_sample, 18, CHURN),
    "euler_35": (euler_sample, 35, {}),
    "heun_35": (heun_sample, 35, {}),
    "heun_churn_35": (heun_sample, 35, CHURN),
    "euler_70": (euler_sample, 70, {}),
}
N_PROJ = 128


def evaluate(denoiser, mix, n_samples: int, seed: int, progress: bool = True) -> dict:
    """Run every sampler of SAMPLERS from the same starting noise; measure against the data."""
    ref = mix.sample(4 * n_samples, torch.Generator().manual_seed(seed + 1))
    sliced_w = SlicedWasserstein(ref, N_PROJ, generator=torch.Generator().manual_seed(seed + 3))
    noise = torch.randn(n_samples, 2, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)
    out = {}
    for name, (sampler, steps, extra) in SAMPLERS.items():
        sigmas = karras_sigmas(steps)
        kwargs = dict(extra)
        if "s_churn" in kwargs:
            kwargs["generator"] = torch.Generator().manual_seed(seed + 2)
        t0 = time.perf_counter()
        x, nfe = sampler(denoiser, noise * sigmas[0], sigmas, progress=progress, return_nfe=True, **kwargs)
        mean_err, std_err = moment_errors(x, mix.mean, mix.std)
        sw = sliced_w(x)
        out[name] = {"nfe": nfe, "mean_err": round(mean_err, 5), "std_err": round(std_err, 5),
                     "sliced_w": round(sw, 5), "seconds": round(time.perf_counter() - t0, 2)}
    # What two honest samples of the data score against each other: the floor for sliced_w.
    other = mix.sample(n_samples, torch.Generator().manual_seed(seed + 4))
    floor = sliced_w(other)
    mean_err, std_err = moment_errors(other, mix.mean, mix.std)
    out["data_itself"] = {"nfe": 0, "mean_err": round(mean_err, 5), "std_err": round(std_err, 5),
                          "sliced_w": round(floor, 5), "seconds": 0.0}
    return out


def train_toy(mix, steps: int, seed: int, progress: bool = True):
    """A small MLP denoiser trained on fresh samples of the mixture (EDM loss, EDM's noise levels)."""
    from ttlib.train import TrainConfig, fit

    model = Precond(ToyMLP(2, hidden=128, depth=3), sigma_data=mix.sigma_data)
    res = fit(model, EDMLoss(p_mean=-1.2, p_std=1.2), lambda n, g: mix.sample(n, g),
              TrainConfig(steps=steps, batch_size=512, lr=2e-3, seed=seed, bf16=False,
                          schedule="cosine", desc="bench edm: toy", progress=progress))
    model.eval()
    return model, res


def table(results: dict) -> str:
    lines = [f"{'section':<14} {'sampler':<15} {'NFE':>4} {'mean err':>9} {'std err':>8} "
             f"{'sliced W':>9} {'s':>6}"]
    for section, rows in results.items():
        if section == "meta":
            continue
        for name, r in rows.items():
            lines.append(f"{section:<14} {name:<15} {r['nfe']:>4} {100 * r['mean_err']:>8.2f}% "
                         f"{100 * r['std_err']:>7.2f}% {r['sliced_w']:>9.4f} {r['seconds']:>6.1f}")
    return "\n".join(lines)


def check_targets(rows: dict) -> list[tuple[str, bool]]:
    h18, h35 = rows["heun_18"], rows["heun_35"]
    return [
        ("Heun 18: mean and std error <= 5%", max(h18["mean_err"], h18["std_err"]) <= 0.05),
        ("Heun 35: mean and std error <= 2%", max(h35["mean_err"], h35["std_err"]) <= 0.02),
        ("Heun 18 (35 NFE) closer than Euler 35 (35 NFE)", h18["sliced_w"] < rows["euler_35"]["sliced_w"]),
    ]


def main(argv=None) -> int:
    cfg = config.profile().edm
    p = argparse.ArgumentParser(prog="python -m ttlib bench edm", description=__doc__.split("\n")[0])
    p.add_argument("--json", type=Path, help="write the results here")
    p.add_argument("--samples", type=int, default=cfg.bench_samples,
                   help=f"samples per sampler (profile: {cfg.bench_samples})")
    p.add_argument("--trained-samples", type=int, default=None,
                   help="samples per sampler for the trained model (default: a fifth of --samples; "
                        "its own errors are larger, so fewer samples resolve them)")
    p.add_argument("--train-steps", type=int, default=cfg.bench_train_steps,
                   help=f"training steps of the toy model; 0 skips it (profile: {cfg.bench_train_steps})")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.samples < 100:
        p.error("--samples must be at least 100")
    progress = not args.no_progress
    # Small tensors: one thread is faster than two that fight other processes for the cores.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _run(args, progress)
    finally:
        torch.set_num_threads(threads)


def _run(args, progress: bool) -> int:
    trained_samples = args.trained_samples or max(100, args.samples // 5)
    t0 = time.perf_counter()
    mix = ring_mixture(k=8, radius=1.0, std=0.1)
    results = {"exact_mixture": evaluate(mix, mix, args.samples, args.seed, progress)}
    if args.train_steps > 0:
        model, res = train_toy(mix, args.train_steps, args.seed, progress)

        def denoiser(x, sigma):
            return model(x.float(), sigma.float()).to(x.dtype)

        with torch.no_grad():
            results["trained_toy"] = evaluate(denoiser, mix, trained_samples, args.seed, progress)
        train_info = {"steps": args.train_steps, "final_loss": round(sum(res.losses[-50:]) /
                      len(res.losses[-50:]), 4), "train_seconds": round(res.wall_time_s, 1)}
    else:
        train_info = None
    results["meta"] = {
        "data": "ring of 8 Gaussians, radius 1, std 0.1 (sigma_data %.4f)" % mix.sigma_data,
        "samples": {"exact_mixture": args.samples, "trained_toy": trained_samples},
        "reference_samples": "4 x samples", "n_proj": N_PROJ,
        "schedule": "karras_sigmas(steps, 0.002, 80, rho=7)", "churn": CHURN, "seed": args.seed,
        "trained_toy": train_info, "profile": config.profile_name(),
        "wall_seconds": round(time.perf_counter() - t0, 1),
        "monte_carlo_noise": "about 1/sqrt(samples) of the std for mean_err, a little less for std_err",
    }
    print(table(results))
    for section in ("exact_mixture",):
        for text, ok in check_targets(results[section]):
            print(f"  [{'ok' if ok else 'MISSED'}] {section}: {text}")
    print(f"(exact_mixture: {args.samples} samples per sampler, Monte-Carlo noise ~"
          f"{100 / args.samples ** 0.5:.2f}% of the std; trained_toy: {trained_samples}, ~"
          f"{100 / trained_samples ** 0.5:.2f}%; {results['meta']['wall_seconds']} s)")
    if args.json:
        write_json(args.json, results)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
