"""Warp kernels around the physics: PD control, observations, history, commands, resets."""
