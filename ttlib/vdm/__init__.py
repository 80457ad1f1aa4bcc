"""ttlib.vdm: the latent video model (notebook 02). ``generate`` imagines a plan from a frame and a prompt."""


def generate(*args, **kwargs):
    """See :func:`ttlib.vdm.sampling.generate` (imported on first use: torch models load lazily)."""
    from .sampling import generate as _generate

    return _generate(*args, **kwargs)
