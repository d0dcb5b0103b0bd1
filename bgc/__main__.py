import sys

from .cli import main

if __name__ == "__main__":  # not when a worker process started by spawn re-imports the main module (bgc sweep)
    sys.exit(main())
