"""Build description of the imu_driver package (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "imu_driver"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Smart pole developers",
    maintainer_email="dev@smartpole.example.com",
    description="See package.xml.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "imu_driver_node = imu_driver.node:main",
            "mti-emulator = imu_driver.emulator:main",
            "mti-dump = imu_driver.dump:main",
        ],
    },
)
