from setuptools import find_packages, setup

PACKAGE = "gridnav_perception"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        # Each package installs its own config files (gridnav_core.config finds them there).
        ("share/" + PACKAGE + "/config", ["../../config/perception.yaml", "../../config/camera.yaml",
                                          "../../config/onboard.yaml", "../../config/arena.yaml"]),
    ],
    # Dependencies are declared in package.xml (rosdep) and pinned in the
    # repository's requirements.txt (pip); none are repeated here.
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="gridnav developers",
    description="Overhead camera image to the grid state and the robot pose (OpenCV), the perception node, a camera driver and a calibration helper.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "perception = gridnav_perception.perception_node:main",
            "camera = gridnav_perception.camera_node:main",
            "onboard_perception = gridnav_perception.onboard_perception_node:main",
            "mapper = gridnav_perception.mapper_node:main",
        ],
        # The nodes `ros2 run gridnav_core container NAME ...` can compose in one process.
        "gridnav.nodes": [
            "perception = gridnav_perception.perception_node:PerceptionNode",
            "camera = gridnav_perception.camera_node:CameraNode",
            "onboard_perception = gridnav_perception.onboard_perception_node:OnboardPerceptionNode",
            "mapper = gridnav_perception.mapper_node:MapperNode",
        ],
    },
)
