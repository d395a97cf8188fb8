"""PEP 257 over owc_sim (ament_pep257); settings: ros2_ws/ament_lint.ini."""
import configparser
from pathlib import Path

import pytest
from ament_pep257.main import main

PKG = Path(__file__).resolve().parents[1]
CONFIG = PKG.parents[1] / "ament_lint.ini"


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    cfg = configparser.ConfigParser(interpolation=None)
    assert cfg.read(CONFIG), f"no {CONFIG}"
    ours = cfg["pep257"]
    rc = main(argv=[str(PKG), "--add-ignore", *ours["add-ignore"].split(),
                    "--add-select", *ours["add-select"].split()])
    assert rc == 0, "Found code style errors / warnings"
