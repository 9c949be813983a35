"""slr-warp: SLR quadruped locomotion on NVIDIA Newton and Warp.

The project-root folders ``kernels/`` and ``terrains/`` are the subpackages ``slr_warp.kernels``
and ``slr_warp.terrains`` through the package mapping in ``pyproject.toml``: install the checkout
(``pip install -e .``) to import them.
"""

__version__ = "0.1.0"
