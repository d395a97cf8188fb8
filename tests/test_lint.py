"""The ament lint tests of every Python package run in `make test` (issue 11).

Each ament_python package has the standard test/test_flake8.py and test/test_pep257.py (what
`colcon test` runs); this module runs those very test functions, so the two never differ. The
settings, and which rules are relaxed and why: ros2_ws/ament_lint.ini.
"""
import importlib.util
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "ros2_ws" / "src"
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
