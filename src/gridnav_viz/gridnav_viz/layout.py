"""A Foxglove layout that opens every channel of the live view (docs/foxglove_layout.json).

The file is in the form the Foxglove app exports and imports (Layouts -> Import from file):
``configById`` (each panel's settings, keyed ``<panel type>!<id>``) and ``layout`` (the
panels' arrangement as nested row/column splits). The panels' settings are built with
foxglove-sdk's ``foxglove.layouts`` classes, so their keys are the app's.

    python -m gridnav_viz.layout                      # print it
    python -m gridnav_viz.layout --write FILE         # write it (docs/foxglove_layout.json)
    python -m gridnav_viz.layout --namespace /robot1  # for a viz node under a namespace
"""

from __future__ import annotations

import argparse
import json
import sys

import foxglove.layouts as fl

from .channels import channel_specs
from gridnav_core.gridworld import GridSpec

from .geometry import ArenaFrame


def _config(model) -> dict:
    return json.loads(model.to_json())


def panels(namespace: str = "", frame: ArenaFrame | None = None) -> dict[str, dict]:
    """Each panel's settings, by the id the layout places it with."""
    ch = {key: spec.topic for key, spec in channel_specs(namespace).items()}
    grid = GridSpec.from_config()
    frame = frame or ArenaFrame.from_config(grid)
    centre = (frame.width_m / 2, frame.height_m / 2, 0.0)
    three_d = fl.ThreeDeeConfig(
        follow_tf=frame.frame_id, fixed_frame=frame.frame_id, follow_mode="follow-none",
        camera_state=fl.ThreeDeeCameraState(perspective=False, distance=1.6 * max(frame.width_m, frame.height_m),
                                            target=centre, phi=0.0, theta_offset=0.0),
        topics={ch["scene"]: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                ch["path"]: fl.BaseRendererPosesTopicSettings(visible=True, type="line", line_width=0.03,
                                                              gradient=("#1f77b4ff", "#d62728ff")),
                ch["pose"]: fl.BaseRendererPoseTopicSettings(visible=True, type="arrow")})
    episode_outcomes = fl.StateTransitionsConfig(paths=[
        fl.StateTransitionsSeries(value=f"{ch['status']}.status", label="bridge status", timestamp_method="receiveTime"),
        fl.StateTransitionsSeries(value=f"{ch['agent_episode']}.outcome", label="agent: outcome",
                                  timestamp_method="receiveTime"),
        fl.StateTransitionsSeries(value=f"{ch['sim_episode']}.outcome", label="sim: outcome",
                                  timestamp_method="receiveTime"),
        fl.StateTransitionsSeries(value=f"{ch['action']}.heading", label="action", timestamp_method="receiveTime")])
    return {
        "3D!arena": _config(three_d),
        "Image!camera": _config(fl.ImageConfig(image_mode=fl.ImageModeConfig(image_topic=ch["camera"]))),
        "Image!grid": _config(fl.ImageConfig(image_mode=fl.ImageModeConfig(image_topic=ch["grid_image"]))),
        "Plot!q_now": _config(fl.PlotConfig(
            paths=[fl.PlotSeries(value=f"{ch['q_values']}.q[:]", label="Q by heading (0 = N ... 7 = NW)",
                                 enabled=True, timestamp_method="receiveTime")],
            x_axis_val="index", show_legend=True, legend_display="top")),
        "Plot!q_time": _config(fl.PlotConfig(
            paths=[fl.PlotSeries(value=f"{ch['q_values']}.q[{k}]", label=f"Q {heading}", enabled=True,
                                 timestamp_method="receiveTime") for k, heading in enumerate(grid.headings)],
            x_axis_val="timestamp", show_legend=True, legend_display="top")),
        "StateTransitions!status": _config(episode_outcomes),
        "RawMessages!agent_episode": _config(fl.RawMessagesConfig(topic_path=ch["agent_episode"], expansion="all")),
        "RawMessages!sim_episode": _config(fl.RawMessagesConfig(topic_path=ch["sim_episode"], expansion="all")),
        "RawMessages!q_values": _config(fl.RawMessagesConfig(topic_path=ch["q_values"], expansion="all")),
    }


def _split(direction: str, first, second, percent: float) -> dict:
    return {"direction": direction, "first": first, "second": second, "splitPercentage": percent}


def layout(namespace: str = "", frame: ArenaFrame | None = None) -> dict:
    """The whole layout: 3D scene and the two pictures on the left, Q-values, states and records right."""
    left = _split("column", "3D!arena", _split("row", "Image!camera", "Image!grid", 55), 55)
    right = _split("column",
                   _split("row", "Plot!q_now", "Plot!q_time", 50),
                   _split("column", "StateTransitions!status",
                          _split("row", "RawMessages!agent_episode",
                                 _split("row", "RawMessages!sim_episode", "RawMessages!q_values", 50), 33), 40), 35)
    return {"configById": panels(namespace, frame), "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1}, "layout": _split("row", left, right, 55)}


def text(namespace: str = "", frame: ArenaFrame | None = None) -> str:
    return json.dumps(layout(namespace, frame), indent=2) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gridnav_viz.layout", description=__doc__.splitlines()[0])
    parser.add_argument("--write", metavar="FILE", help="write the layout to FILE instead of printing it")
    parser.add_argument("--namespace", default="", help="the viz node's namespace (default: the root)")
    args = parser.parse_args(argv)
    out = text(args.namespace)
    if args.write:
        try:
            with open(args.write, "w") as f:
                f.write(out)
        except OSError as exc:
            print(f"error: cannot write {args.write}: {exc.strerror}", file=sys.stderr)
            return 1
    else:
        sys.stdout.write(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
