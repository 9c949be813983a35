"""Shared test set-up: Warp on the CPU device, without its per-module load messages."""

import logging

import warp as wp

wp.config.log_level = logging.WARNING
wp.init()
