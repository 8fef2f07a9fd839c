"""``python -m stella_bench`` is the same as the ``stella-bench`` command."""

import sys

from stella_bench.cli._console import main

sys.exit(main())
