"""The ament lint tests of every Python package run in `make test` (issue 11).

Each ament_python package has the standard test/test_flake8.py and test/test_pep257.py (what
`colcon test` runs); this module runs those very test functions, so the two never differ. The
settings, and which rules are relaxed and why: ros2_ws/ament_lint.ini.
"""
import configparser
import contextlib
import importlib.util
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "ros2_ws" / "src"
CONFIG = REPO / "ros2_ws" / "ament_lint.ini"
PACKAGES = ("owc_common", "owc_sim", "owc_policy", "owc_hw", "owc_bringup")
LINTERS = ("flake8", "pep257")


def package_test(pkg: str, linter: str):
    """The test_<linter> function of ``pkg``'s test/test_<linter>.py."""
    path = SRC / pkg / "test" / f"test_{linter}.py"
    spec = importlib.util.spec_from_file_location(f"{pkg}_test_{linter}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return getattr(module, f"test_{linter}")


@pytest.mark.linter
@pytest.mark.parametrize("linter", LINTERS)
@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_lint(pkg, linter):
    package_test(pkg, linter)()


def test_every_python_package_has_the_lint_tests():
    python_pkgs = sorted(p.parent.name for p in SRC.glob("*/setup.py"))
    assert python_pkgs == sorted(PACKAGES)
    for pkg in python_pkgs:
        root = ET.parse(SRC / pkg / "package.xml").getroot()
        test_deps = {e.text.strip() for e in root.iter("test_depend")}
        for linter in LINTERS:
            assert (SRC / pkg / "test" / f"test_{linter}.py").is_file(), (pkg, linter)
            assert f"ament_{linter}" in test_deps, (pkg, linter)


# owc_sim/core is being refactored (issue 11) and owc_sim's lint tests leave it out until its
# style fixes land; linted here meanwhile, so what is left shows in every run. Once these pass
# (XPASS), drop owc_sim's EXCLUDE and these two tests.
CORE_XFAIL = pytest.mark.xfail(reason="issue 11: owc_sim/core's style fixes land with its "
                                      "refactoring", strict=False)


@pytest.mark.linter
@CORE_XFAIL
def test_owc_sim_core_flake8():
    from ament_flake8.main import main_with_errors

    with contextlib.chdir(SRC / "owc_sim"):
        rc, errors = main_with_errors(argv=["--config", str(CONFIG), "owc_sim/core"])
    assert rc == 0, "%d errors:\n" % len(errors) + "\n".join(errors)


@pytest.mark.linter
@CORE_XFAIL
def test_owc_sim_core_pep257():
    from ament_pep257.main import main

    ours = configparser.ConfigParser(interpolation=None)
    ours.read(CONFIG)
    rc = main(argv=[str(SRC / "owc_sim" / "owc_sim" / "core"),
                    "--add-ignore", *ours["pep257"]["add-ignore"].split(),
                    "--add-select", *ours["pep257"]["add-select"].split()])
    assert rc == 0
