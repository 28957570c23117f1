"""``python -m jaxprm COMMAND ...``: the `jaxprm` command line."""

import sys

from .cli import main

sys.exit(main())
