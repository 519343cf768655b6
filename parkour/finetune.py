"""python -m parkour.finetune [hydra overrides] -- see conf/finetune.yaml and parkour/cli.py."""

import sys

from parkour.cli import main

if __name__ == "__main__":
    sys.exit(main("finetune"))
