"""python -m parkour.pretrain [hydra overrides] -- see conf/pretrain.yaml and parkour/cli.py."""

import sys

from parkour.cli import main

if __name__ == "__main__":
    sys.exit(main("pretrain"))
