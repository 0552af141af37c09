import sys

from safe_hri_cli.main import main

sys.exit(main())
