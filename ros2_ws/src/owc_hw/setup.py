from setuptools import find_packages, setup

PACKAGE = "owc_hw"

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
    description="OWC link layer and transceiver, camera line scan + Sim2Real, toio drive, "
                "firmware.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "linescan_node = owc_hw.linescan_node:main",
            "transceiver_node = owc_hw.transceiver_node:main",
            "camera_node = owc_hw.camera_node:main",
            "toio_node = owc_hw.toio_node:main",
            "mcu_bridge_node = owc_hw.mcu_bridge_node:main",
        ],
    },
)
