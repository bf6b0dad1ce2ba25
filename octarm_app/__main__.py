"""``python -m octarm_app``: the same as the ``octarm-app`` command."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
