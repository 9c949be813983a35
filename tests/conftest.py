"""Shared test set-up: Warp on the CPU device, without its per-module load messages."""

import warp as wp

from slr_warp.envs.device import hide_warp_messages

hide_warp_messages()
wp.init()
