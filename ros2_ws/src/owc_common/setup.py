from setuptools import find_packages, setup

PACKAGE = "owc_common"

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
    description="Shared node parameters, QoS profiles, input checks, codecs of the owc graph.",
    license="Apache-2.0",
)
