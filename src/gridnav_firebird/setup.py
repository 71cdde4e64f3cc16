from setuptools import find_packages, setup

PACKAGE = "gridnav_firebird"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        # Each package installs its own config files (gridnav_core.config finds them there).
        ("share/" + PACKAGE + "/config", ["../../config/firebird.yaml"]),
    ],
    # Dependencies are declared in package.xml (rosdep) and pinned in the
    # repository's requirements.txt (pip); none are repeated here.
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="gridnav developers",
    description="Firebird V 2560 serial bridge: absolute-heading actions to the motor command bytes of the robot's stock serial firmware, and an emulator of that firmware on a pseudo-terminal.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "firebird_bridge = gridnav_firebird.bridge_node:main",
        ],
        # The nodes `ros2 run gridnav_core container NAME ...` can compose in one process.
        "gridnav.nodes": [
            "firebird_bridge = gridnav_firebird.bridge_node:FirebirdBridge",
        ],
    },
)
