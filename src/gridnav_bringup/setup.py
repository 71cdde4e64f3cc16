from setuptools import find_packages, setup

PACKAGE = "gridnav_bringup"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        # Each package installs its own config files (gridnav_core.config finds them there).
        ("share/" + PACKAGE + "/config", ["../../config/bringup.yaml"]),
    ],
    # Dependencies are declared in package.xml (rosdep) and pinned in the
    # repository's requirements.txt (pip); none are repeated here.
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="gridnav developers",
    description="Starts gridnav: the whole graph (bringup), the quickstart of make run, the transfer experiment and the fleet, through one process-supervision module.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "bringup = gridnav_bringup.bringup:main",
            "transfer = gridnav_bringup.transfer:main",
            "measure_moves = gridnav_bringup.measure_moves:main",
            "quickstart = gridnav_bringup.quickstart:main",
            "drill = gridnav_bringup.drill:main",
            "fleet = gridnav_bringup.fleet:main",
        ],
    },
)
