"""python -m parkour.evaluate [hydra overrides] -- see conf/evaluate.yaml and parkour/cli.py."""

import sys

from parkour.cli import main

if __name__ == "__main__":
    sys.exit(main("evaluate"))
