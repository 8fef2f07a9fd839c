"""``python -m stella_bench`` is the same as the ``stella-bench`` command."""

import sys

from stella_bench.cli import main

sys.exit(main())
