"""Train a Go2 locomotion policy with SLR: ``python train_slr.py --num-envs 4096 --device cuda``."""

import sys

if __name__ == "__main__":
    try:  # a Ctrl-C while the command line's modules load, before main() takes the signals over
        from slr_warp.cli.train import main
    except KeyboardInterrupt:
        print("train_slr.py: stopped", file=sys.stderr)
        sys.exit(130)
    sys.exit(main())
