from setuptools import find_packages, setup

PACKAGE = "gridnav_core"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        # Each package installs its own config files (gridnav_core.config finds them there).
        ("share/" + PACKAGE + "/config", ["../../config/gridnav.yaml", "../../config/fastdds.xml",
                                             "../../config/fastdds_localhost.xml",
                                             "../../config/fastdds_network.xml"]),
    ],
    # Dependencies are declared in package.xml (rosdep) and pinned in the
    # repository's requirements.txt (pip); none are repeated here.
    install_requires=["setuptools"],
    entry_points={
        "console_scripts": [
            "container = gridnav_core.container:main",
        ],
    },
    zip_safe=True,
    maintainer="gridnav developers",
    description="The contract every gridnav node shares (the grid world and its /grid_state encoding, every topic, service and QoS) and the node plumbing, config loading and image conversion they use.",
    license="Apache-2.0",
)
