"""``python -m api``: ``gcs-planner serve`` without the installed entry point."""

import sys

from api.cli import main

sys.exit(main())
