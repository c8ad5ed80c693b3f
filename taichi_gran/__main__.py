"""``python -m taichi_gran``: the ``taichi-gran`` command line."""
import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
