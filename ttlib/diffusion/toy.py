"""Toy data whose ideal denoiser is known exactly, other 2D toys, and distances between samples.

For data y ~ N(mu, S) and x = y + sigma n, the best possible denoiser (least squares) is the
posterior mean E[y | x] = mu + S (S + sigma^2 I)^-1 (x - mu). For a mixture of Gaussians it is the
same per component, weighted by how likely each component is to have produced x. With these in
hand a sampler can be tested on its own: any error left is the sampler's, not a network's.
"""
from __future__ import annotations

import math

import torch

from ._validate import as_tensor, per_sample, positive


class GaussianMixture:
    """A mixture of K Gaussians in d dimensions, with its exact denoiser.

    weights (K,) (normalised here), means (K, d), covs (K, d, d). Calling the object, or
    ``denoise(x, sigma)``, gives E[y | x] for x = y + sigma n; x is (B, d), sigma a number or (B,).
    """

    def __init__(self, weights, means, covs):
        self.weights = as_tensor(weights, "weights").double()
        self.means = as_tensor(means, "means").double()
        self.covs = as_tensor(covs, "covs").double()
        k, d = self.means.shape
        if self.weights.shape != (k,) or self.covs.shape != (k, d, d):
            raise ValueError(f"weights (K,), means (K, d), covs (K, d, d) must agree, got "
                             f"{tuple(self.weights.shape)}, {(k, d)}, {tuple(self.covs.shape)}")
        positive(self.weights, "weights")
        self.weights = self.weights / self.weights.sum()
        self.dim = d
        # isotropic components (S_k = v_k I) get a faster path in denoise()
        eye = torch.eye(d, dtype=torch.float64)
        v = self.covs.diagonal(dim1=1, dim2=2).mean(1)
        self._iso = v if torch.allclose(self.covs, v[:, None, None] * eye) else None

    @property
    def mean(self) -> torch.Tensor:
        return (self.weights[:, None] * self.means).sum(0)

    @property
    def cov(self) -> torch.Tensor:
        second = (self.weights[:, None, None]
                  * (self.covs + self.means[:, :, None] * self.means[:, None, :])).sum(0)
        return second - self.mean[:, None] * self.mean[None, :]

    @property
    def std(self) -> torch.Tensor:
        """Per-coordinate standard deviation."""
        return self.cov.diagonal().sqrt()

    @property
    def sigma_data(self) -> float:
        """One number for the data's scale: the root mean variance over coordinates (EDM's sigma_data)."""
        return float(self.cov.diagonal().mean().sqrt())

    def sample(self, n: int, generator=None) -> torch.Tensor:
        comp = torch.multinomial(self.weights, n, replacement=True, generator=generator)
        chol = torch.linalg.cholesky(self.covs)
        z = torch.randn(n, self.dim, generator=generator, dtype=torch.float64)
        y = self.means[comp] + (chol[comp] @ z[:, :, None])[:, :, 0]
        return y.to(torch.get_default_dtype())

    def denoise(self, x: torch.Tensor, sigma) -> torch.Tensor:
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise ValueError(f"x must have shape (B, {self.dim}), got {tuple(x.shape)}")
        s = positive(sigma, "sigma").double().to(x.device)
        if s.ndim == 1 and (s == s[0]).all():  # a sampler's call: one sigma for all, much cheaper
            s = s[0]
        s = per_sample(s, x)  # () or (B, 1)
        xd = x.double()
        if self._iso is not None:
            return self._denoise_isotropic(xd, s).to(x.dtype)
        eye = torch.eye(self.dim, dtype=torch.float64, device=x.device)
        # Each component, blurred by the noise: N(mu_k, S_k + sigma^2 I); shapes (K, d, d) or (B, K, d, d).
        var = self.covs.to(x.device) + (s[..., None, None] ** 2 if s.ndim else s**2) * eye
        diff = xd[:, None, :] - self.means.to(x.device)                 # (B, K, d)
        pattern = "kij,bkj->bki" if var.ndim == 3 else "bkij,bkj->bki"
        solved = torch.einsum(pattern, torch.linalg.inv(var), diff)     # (S + s^2 I)^-1 (x - mu)
        log_lik = -0.5 * ((diff * solved).sum(-1) + torch.logdet(var) + self.dim * math.log(2 * math.pi))
        resp = torch.softmax(log_lik + self.weights.log().to(x.device), dim=1)  # p(component | x)
        post_mean = self.means.to(x.device) + torch.einsum("kij,bkj->bki", self.covs.to(x.device), solved)
        return (resp[..., None] * post_mean).sum(1).to(x.dtype)

    def _denoise_isotropic(self, x, s):
        # The same formula when every S_k = v_k I: scalars instead of matrices (much faster).
        v = self._iso.to(x.device) + s**2                                # (K,) or (B, K)
        means = self.means.to(x.device)
        dist2 = (x**2).sum(1, keepdim=True) - 2 * x @ means.T + (means**2).sum(1)  # |x - mu_k|^2
        log_lik = -0.5 * (dist2 / v + self.dim * v.log())
        resp = torch.softmax(log_lik + self.weights.log().to(x.device), dim=1)
        shrink = resp * self._iso.to(x.device) / v                       # r_k S_k / (S_k + s^2)
        return resp @ means + shrink.sum(1, keepdim=True) * x - shrink @ means

    __call__ = denoise


def gaussian(mean, cov) -> GaussianMixture:
    """A single Gaussian (a mixture of one): its denoiser is mu + S (S + sigma^2 I)^-1 (x - mu)."""
    mean = as_tensor(mean, "mean")
    return GaussianMixture(torch.ones(1), mean[None], as_tensor(cov, "cov")[None])


def ring_mixture(k: int = 8, radius: float = 1.0, std: float = 0.1) -> GaussianMixture:
    """k equal round Gaussians on a circle: well separated modes, a hard case for a sampler."""
    angle = torch.arange(k, dtype=torch.float64) * (2 * math.pi / k)
    means = radius * torch.stack([angle.cos(), angle.sin()], 1)
    covs = (std**2) * torch.eye(2, dtype=torch.float64).expand(k, 2, 2)
    return GaussianMixture(torch.ones(k), means, covs)


def two_moons(n: int, noise: float = 0.06, generator=None) -> torch.Tensor:
    """Two interleaved half circles, centred and scaled to about unit spread."""
    t = torch.rand(n, generator=generator) * math.pi
    upper = torch.rand(n, generator=generator) < 0.5
    x = torch.where(upper, t.cos(), 1 - t.cos())
    y = torch.where(upper, t.sin(), 0.5 - t.sin())
    pts = torch.stack([x - 0.5, y - 0.25], 1)
    return pts + noise * torch.randn(n, 2, generator=generator)


def swiss_roll(n: int, noise: float = 0.03, generator=None) -> torch.Tensor:
    """A 2D spiral: one thin curved manifold, so D must learn its shape at small sigma."""
    t = 1.5 * math.pi * (1 + 2 * torch.rand(n, generator=generator))
    pts = torch.stack([t * t.cos(), t * t.sin()], 1) / 10
    return pts + noise * torch.randn(n, 2, generator=generator)


TOY_2D = {
    "ring": lambda n, generator=None: ring_mixture().sample(n, generator),
    "moons": two_moons,
    "swiss_roll": swiss_roll,
}


def sample_toy(name: str, n: int, generator=None) -> torch.Tensor:
    """n points (n, 2) of a named 2D toy distribution: one of TOY_2D."""
    if name not in TOY_2D:
        raise ValueError(f"name must be one of {sorted(TOY_2D)}, got {name!r}")
    return TOY_2D[name](n, generator=generator)


class SlicedWasserstein:
    """Sliced 2-Wasserstein distance to a fixed reference cloud (n, d), its projections kept sorted.

    Project onto n_proj random unit directions; in 1D optimal transport matches sorted points, so
    W2 is the RMS gap between quantiles. ``sw(samples)`` = sqrt(mean over directions of W2^2).
    Reusing one object compares many sample sets with the same directions, cheaply.
    """

    def __init__(self, reference: torch.Tensor, n_proj: int = 128, generator=None):
        if reference.ndim != 2:
            raise ValueError(f"reference must be a point cloud (n, d), got {tuple(reference.shape)}")
        if int(n_proj) != n_proj or n_proj < 1:
            raise ValueError(f"n_proj must be a positive integer, got {n_proj!r}")
        dirs = torch.randn(reference.shape[1], int(n_proj), generator=generator, dtype=torch.float64)
        self.dirs = dirs / dirs.norm(dim=0, keepdim=True)
        self.sorted_ref = self._project(reference)

    def __call__(self, samples: torch.Tensor) -> float:
        if samples.ndim != 2 or samples.shape[1] != self.dirs.shape[0]:
            raise ValueError(f"a and b must be point clouds (n, d) of the same d, got "
                             f"{tuple(samples.shape)} against d={self.dirs.shape[0]}")
        pa, pb = self._project(samples), self.sorted_ref
        if pa.shape[1] != pb.shape[1]:  # compare at common quantile levels
            m = min(pa.shape[1], pb.shape[1])
            q = (torch.arange(m, dtype=torch.float64) + 0.5) / m
            pa, pb = pa[:, (q * pa.shape[1]).long()], pb[:, (q * pb.shape[1]).long()]
        return float(((pa - pb) ** 2).mean().sqrt())

    def _project(self, points):
        # (n_proj, n), each row sorted: sorting along the contiguous axis is several times faster
        return (self.dirs.T @ points.double().T).sort(1).values


def sliced_wasserstein(a: torch.Tensor, b: torch.Tensor, n_proj: int = 128, generator=None) -> float:
    """Sliced 2-Wasserstein distance between point clouds a (n, d) and b (m, d); see SlicedWasserstein."""
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"a and b must be point clouds (n, d) of the same d, got {tuple(a.shape)}, "
                         f"{tuple(b.shape)}")
    return SlicedWasserstein(b, n_proj, generator)(a)


def moment_errors(samples: torch.Tensor, mean, std) -> tuple[float, float]:
    """(error in mean, error in std) of samples (n, d), relative to the data's std, worst coordinate."""
    mean, std = as_tensor(mean, "mean").double(), as_tensor(std, "std").double()
    s = samples.double()
    mean_err = ((s.mean(0) - mean).abs() / std).max()
    std_err = ((s.std(0) - std).abs() / std).max()
    return float(mean_err), float(std_err)
