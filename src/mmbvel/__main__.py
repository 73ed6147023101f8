"""``python -m mmbvel``: the command line, as the ``mmbvel`` command."""

import sys

from mmbvel.cli.main import main

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
