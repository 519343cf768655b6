"""The layers the tree shows: envs < parkour < codesign, no import cycles inside a package (import-linter contracts
in pyproject.toml), and one way of composing a config."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("envs", "parkour", "codesign")


def test_import_contracts_hold():
    r = subprocess.run([sys.executable, "-c", "from importlinter.cli import lint_imports_command as m; m()",
                        "--config", "pyproject.toml", "--no-cache"], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "2 kept, 0 broken" in r.stdout


def test_every_config_is_composed_by_envs_config():
    # Hydra's compose API, @hydra.main or a hand-read conf/ file anywhere else would be a second way to build a
    # config, with its own defaults and its own error messages.
    pattern = re.compile(r"initialize_config_dir\(|^\s*@hydra\.main|OmegaConf\.load\([^)]*conf/|safe_load\([^)]*conf/")
    offenders = [f"{p.relative_to(ROOT)}:{i}" for pkg in (*PACKAGES, "tests") for p in sorted((ROOT / pkg).rglob("*.py"))
                 if p != ROOT / "envs" / "config.py" and p != Path(__file__).resolve()
                 for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not offenders, offenders
