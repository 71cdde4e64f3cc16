"""bringup's modes (gridnav_bringup.modes): the declarations, the rules that combine them, --help.

No ROS and no processes: parse_args, combine and plan_graph are pure (plan_graph only looks up
executables); test_bringup.py and test_bringup_record.py run the modes' graphs.
"""

import argparse
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from gridnav_bringup import modes
from gridnav_bringup.bringup import load_file, parse_args, parser, plan_graph
from gridnav_bringup.modes import (SIM, BringupError, Fill, Mode, Option, OptionValue, Refusal, check_declarations,
                                   check_options, combine)

REPO = Path(__file__).resolve().parents[1]


def namespace(**given):
    """bringup's options as argparse leaves them when not given, with ``given`` on top."""
    return argparse.Namespace(**{**vars(parse_args([])), **given})


def mode(flag, **declared):
    return Mode(option=Option(flag, "a test mode"), **declared)


# --------------------------------------------------------------------- the declarations
def test_the_declared_modes_combine_without_conflict_and_need_no_ros():
    assert check_declarations() == []
    assert [m.flag for m in modes.MODES] == ["--camera", "--foxglove", "--record", "--console", "--onboard",
                                             "--compose"]
    code = "import sys, gridnav_bringup.modes; print(sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy'))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stderr


def test_every_refused_option_is_one_of_bringups():
    flags = {flag for action in parser()._actions for flag in action.option_strings}
    for m in modes.MODES:
        assert {r.flag for r in m.refuses} <= flags, m.flag


@pytest.mark.parametrize("declared, problem", [
    ((mode("--robot", replaces=(SIM,), refuses=(Refusal("--world", "no sim"),)),),
     "--robot leaves the sim out but does not refuse --mode"),
    ((mode("--a", fills=(Fill("{x}", "a", lambda v, cwd: v),)), mode("--b", fills=(Fill("{x}", "b", lambda v, cwd: v),))),
     "--a and --b both fill ['{x}']"),
    ((mode("--a", replaces=("perception",)), mode("--b", sets={"perception": {"rate": 5}})),
     "--a and --b: --a leaves out ['perception'], which --b uses"),
    ((mode("--a", sets={"viz": {"port": 1}}), mode("--b", enables=("viz",), sets={"viz": {"port": 2}})),
     "--a and --b both set viz's ['port']"),
    ((mode("--a"), mode("--a")), "--a is declared twice"),
    ((mode("--a", replaces=("viz",), enables=("viz",)),), "--a both leaves out and uses ['viz']"),
    ((Mode(option=Option("--a", "x"), companions=(Option("--b", "y"),)),),
     "--a's companion --b says nothing for when it comes without --a"),
])
def test_declarations_that_would_pull_the_graph_two_ways_are_caught(declared, problem):
    assert problem in check_declarations(declared)


def test_modes_that_refuse_each_other_may_touch_the_same_entries():
    a = mode("--a", replaces=(SIM,), enables=("robot",), fills=(Fill("{x}", "a", lambda v, cwd: v),),
             refuses=(Refusal("--world", "no sim"), Refusal("--mode", "no sim"), Refusal("--b", "one or the other")))
    b = mode("--b", sets={SIM: {"world": "grid"}}, fills=(Fill("{x}", "b", lambda v, cwd: v),))
    assert check_declarations((a, b)) == []
    assert modes.refused_together((a, b)) == {"--a": ["--world", "--mode", "--b"], "--b": ["--a"]}


# --------------------------------------------------------------------- the user's options
@pytest.mark.parametrize("given, line", [
    ({"camera": " "}, "--camera needs a SOURCE: /dev/video0, an index such as 0, a video file or a stream URL"),
    ({"camera": "0"}, "--camera needs --port, the robot's serial port (e.g. /dev/ttyUSB0)"),
    ({"camera": "0", "port": "/dev/ttyUSB0", "world": "grid"}, "--world is the sim's option; with --camera there is no sim"),
    ({"camera": "0", "port": "/dev/ttyUSB0", "mode": "direct"}, "--mode is the sim's option; with --camera there is no sim"),
    ({"port": "/dev/ttyUSB0"}, "--port is the real robot's serial port and goes with --camera; the sim makes its own"),
    ({"foxglove": 0}, "--foxglove PORT must be a TCP port 1..65535 or -1 (any free port), got 0"),
    ({"foxglove": 70000}, "--foxglove PORT must be a TCP port 1..65535 or -1 (any free port), got 70000"),
    ({"camera": "0", "port": "/dev/ttyUSB0", "time_scale": 2.0, "record": "bag", "foxglove": -1, "compose": True}, None),
    ({"foxglove": modes.FOXGLOVE_DEFAULT}, None),
    ({"console": 0}, "--console PORT must be a TCP port 1..65535 or -1 (any free port), got 0"),
    ({"console_bind": "0.0.0.0"}, "--console-bind is the console's address and goes with --console"),
    ({"console": modes.CONSOLE_DEFAULT, "console_bind": "0.0.0.0", "foxglove": -1, "record": "bag"}, None),
    ({}, None),
])
def test_options_that_do_not_go_together_are_one_line(given, line):
    assert check_options(namespace(**given)) == line


def test_parse_args_refuses_with_the_modes_line(capsys):
    with pytest.raises(SystemExit) as exit_:
        parse_args(["--camera", "0", "--port", "/dev/ttyUSB0", "--world", "grid"])
    assert exit_.value.code == 2
    errors = [x for x in capsys.readouterr().err.splitlines() if "error" in x]
    assert errors == ["bringup: error: --world is the sim's option; with --camera there is no sim"]


def test_a_refusal_between_two_modes_is_one_line_either_way():
    a = mode("--a", refuses=(Refusal("--b", "cannot go with --a: both drive the motors"),))
    b = Mode(option=Option("--b", "another", {"action": "store_true"}))
    args = parse_args(["--b"], declared=modes.MODES + (a, b))
    assert args.b is True and args.a is None
    with pytest.raises(SystemExit):
        parse_args(["--b", "--a", "x"], declared=modes.MODES + (a, b))
    assert check_options(argparse.Namespace(**{**vars(args), "a": "x"}), (a, b)) == \
        "--b cannot go with --a: both drive the motors"
    assert "--a A a test mode. Refuses --b" in help_text(modes.MODES + (a, b))
    assert "--b another. Refuses --a" in help_text(modes.MODES + (a, b))   # shown on both sides


def help_text(declared=modes.MODES) -> str:
    """The modes' part of --help, argparse's line wrapping undone."""
    text = " ".join(parser(declared).format_help().split())
    return text.split("modes: variants of the graph", 1)[1]


def test_help_lists_every_mode_with_what_it_refuses(capsys):
    with pytest.raises(SystemExit) as exit_:
        parse_args(["--help"])
    assert exit_.value.code == 0 and "modes: variants of the graph" in " ".join(capsys.readouterr().out.split())
    text = help_text()
    # each mode's own line, in the declared order (a flag also shows in other modes' "Refuses")
    places = [text.index(" ".join(m.option.help.split())[:30]) for m in modes.MODES]
    assert places == sorted(places)
    camera = text.split("--camera SOURCE", 1)[1].split("--port PORT", 1)[0]
    assert camera.endswith("a video file or a stream URL) and the bridge on --port. Refuses --world, --mode, --onboard ")
    assert "--port PORT with --camera: the robot's serial port" in text
    assert "--console-bind ADDRESS with --console: the address it listens on" in text
    for flag, after in (("--foxglove [PORT]", "--record DIR"), ("--record DIR", "--console [PORT]")):
        own = text.split(flag, 1)[1].split(after, 1)[0]
        assert own.strip() and "Refuses" not in own, flag   # these go with everything
    for flag, after in (("--console [PORT]", "--console-bind"), ("--compose", None)):
        own = text.split(flag, 1)[1]
        own = own.split(after, 1)[0] if after else own
        assert own.strip().endswith("Refuses --onboard"), (flag, own)   # the on-board graph has neither
    assert "the bridge turns, looks, drives. Refuses --camera, --mode, --compose, --console" in text


# --------------------------------------------------------------------- combining
def test_the_given_modes_are_summed_in_their_declared_order():
    args = namespace(record="bag", compose=True, foxglove=9100, camera="0", port="/dev/ttyUSB0")
    given = combine(args)
    assert [m.flag for m in given.modes] == ["--camera", "--foxglove", "--record", "--compose"]
    assert given.needs == {"camera": "--camera", "viz": "--foxglove", "recorder": "--record"}
    assert given.enables == ["camera", "viz", "recorder"] and given.replaced == {SIM: "--camera"}
    assert given.sets == {"viz": {"foxglove_port": 9100}}
    assert [(f.placeholder, v) for f, v in given.fills] == [("{camera}", "0"), ("{serial_port}", "/dev/ttyUSB0"),
                                                            ("{record_dir}", "bag")]
    assert given.reshapes == [modes.compose]
    assert given.fillers == {"{camera}": "--camera", "{serial_port}": "--camera", "{record_dir}": "--record"}
    assert combine(namespace(foxglove=modes.FOXGLOVE_DEFAULT)).sets == {}   # the viz node's own port
    assert combine(namespace(console=modes.CONSOLE_DEFAULT)).sets == {}    # the console's own port and address
    assert combine(namespace(console=9200, console_bind="0.0.0.0")).sets == {"console": {"port": 9200,
                                                                                        "bind": "0.0.0.0"}}
    assert combine(namespace(console=modes.CONSOLE_DEFAULT)).enables == ["console"]
    plain = combine(namespace())
    assert (plain.modes, plain.needs, plain.replaced, plain.sets, plain.fills, plain.reshapes) == ([], {}, {}, {}, [], [])


def test_an_option_value_may_come_from_a_companion():
    m = Mode(option=Option("--panel", "x", {"nargs": "?", "type": int, "const": -2}),
             companions=(Option("--panel-bind", "y", alone="goes with --panel"),),
             enables=("panel",), sets={"panel": {"port": OptionValue(), "bind": OptionValue("panel_bind")}})
    ns = lambda **kw: argparse.Namespace(**{"panel": None, "panel_bind": None, **kw})   # noqa: E731
    assert combine(ns(panel=-2), (m,)).sets == {}
    assert combine(ns(panel=80, panel_bind="0.0.0.0"), (m,)).sets == {"panel": {"port": 80, "bind": "0.0.0.0"}}
    assert check_options(ns(panel_bind="0.0.0.0"), (m,)) == "--panel-bind goes with --panel"


# --------------------------------------------------------------------- a new mode is one declaration
def bringup_file(tmp_path):
    data = yaml.safe_load((REPO / "config" / "bringup.yaml").read_text())
    data["nodes"].append({"name": "lamp", "command": [sys.executable, "-c", "pass"], "enabled": False,
                          "parameters": {"colour": "{colour}", "level": 1}})
    path = tmp_path / "bringup.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_a_new_mode_is_one_declaration_and_plans_its_graph(tmp_path):
    (tmp_path / "p.pt").write_bytes(b"")

    def check_colour(colour, cwd):
        if colour not in ("red", "green"):
            raise BringupError(f"--lamp {colour}: red or green")
        return colour.upper()

    lamp = Mode(option=Option("--lamp", "a lamp in perception's place", {"metavar": "COLOUR"}),
                refuses=(Refusal("--compose", "needs perception"),), enables=("lamp",), replaces=("perception",),
                sets={"lamp": {"level": 3}, "agent": {"mode": "train"}}, fills=(Fill("{colour}", "lamp", check_colour),))
    declared = modes.MODES + (lamp,)
    assert check_declarations(declared) == []
    config_path = bringup_file(tmp_path)

    def plan(*argv):
        args = parse_args(["--config", str(config_path), "--policy", str(tmp_path / "p.pt"), *argv], declared)
        nodes, _ = plan_graph(args, load_file(args)[1], config_path, tmp_path, declared)
        return {n["name"]: n for n in nodes}

    assert list(plan()) == ["sim", "perception", "agent", "firebird_bridge"]   # without it: the graph as before
    nodes = plan("--lamp", "green", "--foxglove", "9000")
    assert list(nodes) == ["sim", "agent", "firebird_bridge", "viz", "lamp"]
    assert nodes["lamp"]["parameters"] == {"colour": "GREEN", "level": 3}
    assert nodes["agent"]["parameters"]["mode"] == "train" and nodes["viz"]["parameters"]["foxglove_port"] == 9000
    with pytest.raises(BringupError, match=r"--lamp blue: red or green"):
        plan("--lamp", "blue")
    with pytest.raises(SystemExit):
        parse_args(["--lamp", "red", "--compose"], declared)
    # The placeholder outside its mode: the entry turned on by hand, without --lamp.
    data = yaml.safe_load(config_path.read_text())
    data["nodes"][-1]["enabled"] = True
    config_path.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(BringupError, match=r"node 'lamp': \{colour\} is filled in only with --lamp"):
        plan()


def test_a_mode_whose_entry_is_missing_names_it(tmp_path):
    data = yaml.safe_load((REPO / "config" / "bringup.yaml").read_text())
    data["nodes"] = [e for e in data["nodes"] if e["name"] != "viz"]
    path = tmp_path / "bringup.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    args = parse_args(["--config", str(path), "--foxglove"])
    with pytest.raises(BringupError, match=rf"--foxglove needs a node named 'viz' in {re.escape(str(path))}"):
        plan_graph(args, load_file(args)[1], path, tmp_path)
    data["nodes"] = [e for e in data["nodes"] if e["name"] != SIM]
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    args = parse_args(["--config", str(path)])
    with pytest.raises(BringupError, match=r"no node named 'sim'; bringup needs the sim \(or --camera\)$"):
        plan_graph(args, load_file(args)[1], path, tmp_path)


def test_console_starts_the_console_node_with_its_port_and_address(tmp_path):
    (tmp_path / "p.pt").write_bytes(b"")

    def plan(*argv):
        args = parse_args(["--policy", str(tmp_path / "p.pt"), *argv])
        path, data = load_file(args)
        return {n["name"]: n for n in plan_graph(args, data, path, tmp_path)[0]}

    assert "console" not in plan()
    assert plan("--console")["console"]["parameters"] == {}   # the node's own port and address
    nodes = plan("--console", "9100", "--console-bind", "0.0.0.0", "--compose")
    assert nodes["console"]["parameters"] == {"port": 9100, "bind": "0.0.0.0"}
    assert nodes["console"]["argv"][0].endswith("console")
