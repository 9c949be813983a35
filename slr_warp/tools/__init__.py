"""Tools beside the library: the throughput benchmark (``python -m slr_warp.tools.bench``), the
CUDA-graph capture probe and the kernel precompiler (``slr-precompile``)."""
