from setuptools import find_packages, setup

PACKAGE = "owc_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="owc developers",
    maintainer_email="dev@owc.local",
    description="Batched 2D OWC simulator (pure core) and the sim-twin node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim_node = owc_sim.sim_node:main",
        ],
    },
)
