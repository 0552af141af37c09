"""Train an SB3 agent on a SafeHRI env, with or without the safety filter.

    python scripts/train.py --algo ppo --env reach --filter on --timesteps 600000 --out runs/reach_filter_on

Same options as `safe-hri train` (this script calls it); see docs/api.md.
"""

import sys

from safe_hri_cli.main import main

if __name__ == "__main__":
    sys.exit(main(["train"] + sys.argv[1:]))
