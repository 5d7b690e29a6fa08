"""``python -m jaxplan``: the command line (``jaxplan.cli.main``), for environments where the
``jaxplan`` script is not on the PATH (a virtual environment not activated, a cluster job)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
