"""ttlib.diffusion: EDM (Karras et al. 2022) and SVD's v-prediction variant, from first principles.

* scalings   -- c_skip, c_out, c_in, c_noise (EDM and v) and the loss weights
* noise      -- log-normal training sigmas, the Karras sampling schedule
* samplers   -- Euler and (stochastic) Heun for the probability-flow ODE
* precond    -- the D(x; sigma) wrapper around a raw network F, the training loss
* guidance   -- classifier-free guidance, with a per-frame scale ramp
* toy        -- exact denoisers (Gaussian, mixture), 2D toy data, sliced Wasserstein distance
* nets       -- a toy MLP and a tiny UNet to train with
* images     -- tabletop frames as training images
"""
from .images import frames_to_tensor, load_tabletop_frames, tensor_to_images
from .guidance import cfg_denoiser, guidance_ramp, guided
from .nets import NoiseEmbedding, TinyUNet, ToyMLP
from .noise import karras_sigmas, sample_log_normal_sigmas
from .precond import EDMLoss, Precond, edm_loss
from .samplers import euler_sample, euler_step, heun_sample, heun_step
from .scalings import edm_loss_weight, edm_scalings, v_loss_weight, v_scalings
from .toy import (TOY_2D, GaussianMixture, SlicedWasserstein, gaussian, moment_errors, ring_mixture, sample_toy,
                  sliced_wasserstein, swiss_roll, two_moons)

__all__ = [
    "edm_scalings", "v_scalings", "edm_loss_weight", "v_loss_weight",
    "sample_log_normal_sigmas", "karras_sigmas",
    "euler_step", "heun_step", "euler_sample", "heun_sample",
    "Precond", "edm_loss", "EDMLoss",
    "guided", "cfg_denoiser", "guidance_ramp",
    "GaussianMixture", "gaussian", "ring_mixture", "two_moons", "swiss_roll", "TOY_2D", "sample_toy",
    "sliced_wasserstein", "SlicedWasserstein", "moment_errors",
    "NoiseEmbedding", "ToyMLP", "TinyUNet",
    "load_tabletop_frames", "frames_to_tensor", "tensor_to_images",
]
