"""Diffusion Policy with SDN."""
