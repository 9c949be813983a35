"""Train a Go2 locomotion policy with SLR: ``python train_slr.py --num-envs 4096 --device cuda``."""

import sys

from slr_warp.cli.train import main

if __name__ == "__main__":
    sys.exit(main())
