"""``python -m slr_warp.campaign``: the same as ``slr-campaign``."""

import sys

from slr_warp.cli.campaign import main

sys.exit(main())
