"""Every argparse command line answers --help (argparse formats help strings with %: a stray % only fails there)."""

import importlib

import pytest

CLIS = ["parkour.bench", "parkour.ship", "envs.stand", "envs.bench", "envs.morphology", "codesign.report",
        "codesign.experiments.fig6", "codesign.experiments.dr_comparison", "codesign.experiments.jump_ladder",
        "codesign.experiments.curves", "codesign.pipeline"]


@pytest.mark.parametrize("module", CLIS)
def test_help_prints_and_exits_zero(module, capsys):
    main = importlib.import_module(module).main
    with pytest.raises(SystemExit) as ex:
        main(["--help"])
    assert ex.value.code == 0
    assert "usage:" in capsys.readouterr().out
