"""ttlib.diffusion"""
