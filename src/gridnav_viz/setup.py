from setuptools import find_packages, setup

PACKAGE = "gridnav_viz"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # The console's page, script and style sheet ship inside the package: no CDN, no build step.
    package_data={PACKAGE: ["console_assets/*.html", "console_assets/*.js", "console_assets/*.css"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        # Each package installs its own config files (gridnav_core.config finds them there).
        # arena.yaml (the robot and the blocks in metres) is gridnav_sim's too; viz must not need the sim.
        ("share/" + PACKAGE + "/config", ["../../config/viz.yaml", "../../config/console.yaml",
                                          "../../config/arena.yaml"]),
    ],
    # Dependencies are declared in package.xml (rosdep) and pinned in the
    # repository's requirements.txt (pip); none are repeated here.
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="gridnav developers",
    description="The live view: RViz topics (occupancy, path, markers in frame 'arena'), a Foxglove WebSocket server, "
                "and the lab console (a page in a browser that shows and stops the graph).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "viz = gridnav_viz.viz_node:main",
            "console = gridnav_viz.console_node:main",
        ],
        # The nodes `ros2 run gridnav_core container NAME ...` can compose in one process.
        "gridnav.nodes": [
            "viz = gridnav_viz.viz_node:VizNode",
            "console = gridnav_viz.console_node:ConsoleNode",
        ],
    },
)
