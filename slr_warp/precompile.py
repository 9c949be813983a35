"""``python -m slr_warp.precompile``: the kernel precompiler under its earlier name (see
:mod:`slr_warp.tools.precompile`)."""

from slr_warp.tools.precompile import main

if __name__ == "__main__":
    raise SystemExit(main())
