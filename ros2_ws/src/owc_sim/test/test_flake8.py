"""flake8 over owc_sim (ament_flake8); settings: ros2_ws/ament_lint.ini."""
import contextlib
from pathlib import Path

import pytest
from ament_flake8.main import main_with_errors

PKG = Path(__file__).resolve().parents[1]
CONFIG = PKG.parents[1] / "ament_lint.ini"


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    # ament_flake8 looks for AMENT_IGNORE below the working directory: the package's, as in
    # colcon test
    with contextlib.chdir(PKG):
        rc, errors = main_with_errors(argv=["--config", str(CONFIG), "."])
    assert rc == 0, \
        "Found %d code style errors / warnings:\n" % len(errors) + "\n".join(errors)
