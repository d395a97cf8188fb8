from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "owc_policy"


def checkpoint_files() -> list[tuple[str, list[str]]]:
    """Shipped checkpoints go to share/owc_policy/checkpoints/<name>/ (one data_files entry
    per dir).
    """
    entries: dict[str, list[str]] = {}
    for path in sorted(glob("checkpoints/**/*", recursive=True)):
        if Path(path).is_file():
            entries.setdefault(f"share/{PACKAGE}/{Path(path).parent}", []).append(path)
    return sorted(entries.items())


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        *checkpoint_files(),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="owc developers",
    maintainer_email="dev@owc.local",
    description="Learned OWC visual-coordination policies (pure core) and the policy node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "policy_node = owc_policy.policy_node:main",
            "owc-train = owc_policy.learning.train:main",
            "owc-eval = owc_policy.learning.evaluate:main",
        ],
    },
)
