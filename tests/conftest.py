"""Shared test set-up: Warp on the CPU device, quiet."""

import warp as wp

wp.config.quiet = True
wp.init()
