from setuptools import find_packages, setup

PACKAGE = "gridnav_sim"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        # Each package installs its own config files (gridnav_core.config finds them there).
        ("share/" + PACKAGE + "/config", ["../../config/sim.yaml", "../../config/arena.yaml",
                                          "../../config/onboard.yaml", "../../config/robot_moves.yaml"]),
    ],
    # Dependencies are declared in package.xml (rosdep) and pinned in the
    # repository's requirements.txt (pip); none are repeated here.
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="gridnav developers",
    description="The simulator: the paper's grid world (one and batched), its gymnasium environment, the optimal planner, the arena renderer, the physical arena model, and the sim node that stands in for camera plus robot.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "demo = gridnav_sim.demo:main",
            "sim = gridnav_sim.sim_node:main",
            "bringup = gridnav_sim.moved:bringup",
        ],
        # The nodes `ros2 run gridnav_core container NAME ...` can compose in one process.
        "gridnav.nodes": [
            "sim = gridnav_sim.sim_node:SimNode",
        ],
    },
)
