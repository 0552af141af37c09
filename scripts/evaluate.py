"""Evaluate a policy with and without the safety filter, side by side.

    python scripts/evaluate.py --policy runs/reach_filter_on/model.zip --episodes 10 --video

Same options as `safe-hri evaluate` (this script calls it); see docs/api.md.
"""

import sys

from safe_hri_cli.main import main

if __name__ == "__main__":
    sys.exit(main(["evaluate"] + sys.argv[1:]))
