"""slr-warp: SLR quadruped locomotion on NVIDIA Newton and Warp."""

__version__ = "0.1.0"
