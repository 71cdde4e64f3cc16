from setuptools import find_packages, setup

PACKAGE = "gridnav_agent"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        # Each package installs its own config files (gridnav_core.config finds them there).
        ("share/" + PACKAGE + "/config", ["../../config/agent.yaml", "../../config/agent_node.yaml", "../../config/learner.yaml", "../../config/trainer.yaml", "../../config/paper_tables.yaml"]),
    ],
    # Dependencies are declared in package.xml (rosdep) and pinned in the
    # repository's requirements.txt (pip); none are repeated here.
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="gridnav developers",
    description="The paper's Q-network (epsilon-greedy DQN) and a faster learner: presets, training on the simulator, evaluation, checkpoints, the trainer and agent nodes, and the reproduction of Tables II-IV.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "trainer = gridnav_agent.trainer_node:main",
            "reproduce = gridnav_agent.reproduce:main",
            "agent = gridnav_agent.agent_node:main",
            "learner = gridnav_agent.learner_node:main",
            "evaluate = gridnav_agent.evaluate_cli:main",
            "learn_offline = gridnav_agent.offline:main",
            "transfer = gridnav_agent.moved:transfer",
        ],
        # The nodes `ros2 run gridnav_core container NAME ...` can compose in one process.
        "gridnav.nodes": [
            "agent = gridnav_agent.agent_node:AgentNode",
        ],
    },
)
