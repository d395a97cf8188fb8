from glob import glob

from setuptools import find_packages, setup

PACKAGE = "owc_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.py"))),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="owc developers",
    maintainer_email="dev@owc.local",
    description="Launch descriptions, parameter files, recorder and run report of the owc graph.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "recorder_node = owc_bringup.recorder_node:main",
        ],
    },
)
