"""Baselines the paper compares against: the Diffusion Policy (Chi et al., RSS 2023)."""
