"""The layout holds: one direction of dependence, one interface module, one supervision module,
the packages build with colcon as a ROS 2 user would build them, and the README stays short."""

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

from gridnav_core import interfaces as ifc

REPO = Path(__file__).resolve().parent.parent
SRC = REPO / "src"
# Who may import whom: the ground imports nothing of gridnav, the roof everything, nothing upwards.
ALLOWED = {
    "gridnav_core": set(),
    "gridnav_firebird": {"gridnav_core"},
    "gridnav_perception": {"gridnav_core"},
    "gridnav_sim": {"gridnav_core", "gridnav_firebird"},   # the sim emulates the Firebird's firmware
    "gridnav_agent": {"gridnav_core", "gridnav_sim"},       # training runs on the simulator
    "gridnav_viz": {"gridnav_core"},
    "gridnav_bringup": {"gridnav_core", "gridnav_sim", "gridnav_perception", "gridnav_agent", "gridnav_firebird"},
}


def sources(*folders):
    for folder in folders:
        yield from sorted((REPO / folder).rglob("*.py"))


def gridnav_imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                 else [node.module] if isinstance(node, ast.ImportFrom) and node.module and not node.level else [])
        found |= {n.split(".")[0] for n in names if n.startswith("gridnav_")}
    return found


def test_dependencies_point_one_way():
    assert set(ALLOWED) == {p.name for p in SRC.iterdir() if (p / "package.xml").is_file()}
    for package, allowed in ALLOWED.items():
        for path in (SRC / package / package).rglob("*.py"):
            wrong = gridnav_imports(path) - allowed - {package}
            assert not wrong, f"{path.relative_to(REPO)} imports {sorted(wrong)}: {package} may use only {sorted(allowed)}"
        xml = (SRC / package / "package.xml").read_text()
        declared = set(re.findall(r"<exec_depend>(gridnav_\w+)</exec_depend>", xml))
        assert declared == allowed, f"{package}/package.xml declares {sorted(declared)}, its code uses {sorted(allowed)}"


@pytest.mark.parametrize("module", ["gridnav_firebird.bridge_node", "gridnav_perception.perception_node",
                                    "gridnav_agent.agent_node", "gridnav_core.node", "gridnav_core.interfaces"])
def test_a_robot_side_node_loads_no_simulator_gymnasium_or_torch(module):
    heavy = {"gridnav_firebird.bridge_node": ("gymnasium", "torch", "gridnav_sim", "cv2"),
             "gridnav_perception.perception_node": ("gymnasium", "torch", "gridnav_sim"),
             "gridnav_agent.agent_node": ("gymnasium", "gridnav_sim"),   # the policy is torch
             "gridnav_core.node": ("gymnasium", "torch", "cv2", "gridnav_sim", "gridnav_agent"),
             "gridnav_core.interfaces": ("gymnasium", "torch", "cv2", "rclpy")}[module]
    code = f"import sys, {module}; print(sorted(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", f"importing {module} loaded {out.stdout.strip()}"


def test_topic_names_and_qos_profiles_live_in_the_interfaces_module():
    own = SRC / "gridnav_core" / "gridnav_core" / "interfaces.py"
    literal_topic = re.compile(r"create_(publisher|subscription|service|client)\(\s*[\w.]+\s*,\s*[\"']")
    for path in sources("src", "bench", "test"):
        # test_ros2_lite uses topics of its own; test_security plays a stranger with stock rclpy.
        if path == own or path.name in ("test_ros2_lite.py", "test_architecture.py", "test_security.py"):
            continue
        text = path.read_text()
        assert "QoSProfile(" not in text, f"{path.relative_to(REPO)} builds a QoS profile; take it from interfaces"
        assert not literal_topic.search(text), f"{path.relative_to(REPO)} names a topic by a literal"


def test_the_interface_doc_is_the_modules_table():
    doc = (REPO / "docs" / "interfaces.md").read_text()
    table = doc.split(ifc.BEGIN)[1].split(ifc.END)[0]
    assert table == ifc.markdown_table(), "regenerate it: python -m gridnav_core.interfaces --update docs/interfaces.md"
    names = {t.absolute() for t in ifc.TOPICS} | {s.absolute() for s in ifc.SERVICES}
    assert len(names) == len(ifc.TOPICS) + len(ifc.SERVICES)   # no name twice
    assert ifc.GRID_STATE.absolute("/robot1") == "/robot1/grid_state" and ifc.GRID_STATE.absolute() == "/grid_state"


def test_processes_are_started_by_the_one_supervision_module():
    own = SRC / "gridnav_bringup" / "gridnav_bringup" / "supervise.py"
    for path in sources("src", "bench", "test"):
        # test_ros2_lite runs a generic command-line tool and reads its stdout and stderr apart.
        if path == own or path.name in ("test_architecture.py", "test_ros2_lite.py"):
            continue
        text = path.read_text()
        for pattern in ("subprocess.Popen(", "killpg(", "start_new_session"):
            assert pattern not in text, f"{path.relative_to(REPO)} uses {pattern}; use gridnav_bringup.supervise"
    for user in ("gridnav_bringup/gridnav_bringup/bringup.py", "gridnav_bringup/gridnav_bringup/quickstart.py",
                 "gridnav_bringup/gridnav_bringup/transfer.py"):
        assert "from . import supervise" in (SRC / user).read_text(), user
    assert "from gridnav_bringup import supervise" in (REPO / "test" / "launch_harness.py").read_text()


def test_the_readme_is_a_users_document_of_at_most_8_kb():
    assert len((REPO / "README.md").read_bytes()) <= 8 * 1024


def console_scripts(package: str) -> list[str]:
    text = (SRC / package / "setup.py").read_text()
    return re.findall(r'"(\w+) = [\w.]+:\w+"', text)


@pytest.mark.slow
def test_colcon_builds_every_package_as_a_ros_user_would(tmp_path):
    """The repository as ``src/gridnav`` of a workspace, ``colcon build`` there, every executable
    where ``ros2 run`` looks (``install/<pkg>/lib/<pkg>``), every config file in its package's share."""
    checkout = tmp_path / "src" / "gridnav"
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                           capture_output=True, text=True, check=True).stdout.split()
    for name in files:
        if (REPO / name).is_file() and not name.startswith(("docs/", "bench/")):
            (checkout / name).parent.mkdir(parents=True, exist_ok=True)
            (checkout / name).write_bytes((REPO / name).read_bytes())
    colcon = Path(sys.executable).parent / "colcon"
    out = subprocess.run([str(colcon), "build"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    for package in ALLOWED:
        lib = tmp_path / "install" / package / "lib" / package
        for script in console_scripts(package):
            exe = lib / script
            assert exe.is_file() and exe.stat().st_mode & 0o111, f"{exe} missing or not executable"
        for config_file in re.findall(r"\.\./\.\./config/([\w.]+)", (SRC / package / "setup.py").read_text()):
            assert (tmp_path / "install" / package / "share" / package / "config" / config_file).is_file()
        assert (tmp_path / "install" / package / "share" / "ament_index" / "resource_index" / "packages"
                / package).is_file()
    # The lab console's page ships inside its package (package_data): no CDN, no build step.
    from gridnav_viz.console_server import ASSETS
    for name in ASSETS:
        assert list((tmp_path / "install" / "gridnav_viz").rglob(f"gridnav_viz/console_assets/{name}")), name


def test_the_old_command_names_say_where_they_went():
    ros2 = Path(sys.executable).parent / "ros2"
    env = {"ROS2_LITE_NO_DEFER": "1", "PATH": str(Path(sys.executable).parent)}
    for package, command, new in (("gridnav_sim", "bringup", "ros2 run gridnav_bringup bringup"),
                                  ("gridnav_agent", "transfer", "ros2 run gridnav_bringup transfer")):
        out = subprocess.run([str(ros2), "run", package, command], capture_output=True, text=True, timeout=60, env=env)
        assert out.returncode == 2 and new in out.stderr, out.stderr
    for command in ("bringup", "transfer"):   # the wrappers in bin/ are the roof's (the Makefile installs it last)
        assert "gridnav_bringup" in (Path(sys.executable).parent / command).read_text()
