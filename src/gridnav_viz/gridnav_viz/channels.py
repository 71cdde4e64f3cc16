"""The Foxglove channels of the live view: topic, schema, what each shows (no ROS, no Foxglove import).

A channel is named after the graph's topic it shows (``gridnav_core.interfaces``, under the
node's namespace), so a person sees the names ``ros2 topic list`` gives; the grid state's
picture is ``<grid_state>/image``. The node's Foxglove server (:mod:`gridnav_viz.foxglove_view`)
and the layout (:mod:`gridnav_viz.layout`) both take them from here.
"""

from __future__ import annotations

from dataclasses import dataclass

from gridnav_core import interfaces as ifc

#: JSON schemas of the JSON channels, so Foxglove offers their fields in message paths.
_INT_OR_NULL = {"type": ["integer", "null"]}
ACTION_SCHEMA = {"type": "object", "properties": {
    "action": {"type": "integer", "description": "0..7 = N, NE, E, SE, S, SW, W, NW"},
    "heading": {"type": "string"}, "heading_deg": {"type": "number", "description": "clockwise from north"}}}
Q_SCHEMA = {"type": "object", "properties": {
    "q": {"type": "array", "items": {"type": ["number", "null"]}, "description": "one per heading, N first"},
    "headings": {"type": "array", "items": {"type": "string"}},
    "greedy": {**_INT_OR_NULL, "description": "the heading of the largest Q-value"},
    "action": {**_INT_OR_NULL, "description": "the last action sent"}}}
EPISODE_SCHEMA = {"type": "object", "additionalProperties": True, "properties": {
    "episode": {"type": "integer"},
    "outcome": {"type": "string", "description": f"success, collision, timeout or {ifc.ABORTED}"}}}
STATUS_SCHEMA = {"type": "object", "properties": {
    "status": {"type": "string", "description": ", ".join(ifc.FIREBIRD_STATES)}}}


@dataclass(frozen=True)
class ChannelSpec:
    key: str
    topic: str
    schema: str         # a Foxglove schema name (foxglove.RawImage, ...) or "json"
    what: str
    json_schema: dict | None = None


def camera_topic(onboard: bool = False) -> ifc.Topic:
    """The camera a view shows: the overhead one, or the robot's own (the on-board graph)."""
    return ifc.ONBOARD_IMAGE if onboard else ifc.CAMERA_IMAGE


def channel_specs(namespace: str = "", camera: bool = True, jpeg: bool = False,
                  onboard: bool = False) -> dict[str, ChannelSpec]:
    """The channels, by key; ``camera`` False leaves the camera out, ``jpeg`` sends it compressed;
    ``onboard``: the on-board graph's (its camera, the robot's knowledge as the grid picture, the
    sim's true pose beside the estimate)."""
    def topic(t: ifc.Topic, suffix: str = "") -> str:
        return t.absolute(namespace) + suffix

    specs = [
        ChannelSpec("camera", topic(camera_topic(onboard)), "foxglove.CompressedImage" if jpeg else "foxglove.RawImage",
                    ("the robot's own forward camera" if onboard else "the overhead camera")
                    + ", at most foxglove_image_hz frames a second"),
        ChannelSpec("grid_image", topic(ifc.ONBOARD_GRID_STATE if onboard else ifc.GRID_STATE, "/image"),
                    "foxglove.RawImage",
                    ("what the robot knows as a picture: goal row yellow, obstacles seen green, cells not seen "
                     "yet dark grey, the agent dark, its next heading red" if onboard else
                     "the grid state as a picture: goal row yellow, obstacles green, the agent dark, "
                     "its next heading red")),
        ChannelSpec("pose", topic(ifc.ROBOT_POSE), "foxglove.PoseInFrame",
                    "the robot's pose in frame 'arena' (m)" + (": the mapper's estimate" if onboard else "")),
        ChannelSpec("action", topic(ifc.ACTION), "json", "the heading the agent chose", ACTION_SCHEMA),
        ChannelSpec("q_values", topic(ifc.Q_VALUES), "json", "the Q-values of the 8 headings", Q_SCHEMA),
        ChannelSpec("path", topic(ifc.PATH), "foxglove.PosesInFrame", "the episode's path so far"),
        ChannelSpec("scene", topic(ifc.MARKERS), "foxglove.SceneUpdate",
                    "goal row, obstacles, robot, the way it faces and the heading it is about to take"),
        ChannelSpec("agent_episode", topic(ifc.AGENT_EPISODE), "json", "each episode the agent saw end",
                    EPISODE_SCHEMA),
        ChannelSpec("sim_episode", topic(ifc.SIM_EPISODE), "json", "each episode the sim ended", EPISODE_SCHEMA),
        ChannelSpec("status", topic(ifc.FIREBIRD_STATUS), "json", "the Firebird bridge's status", STATUS_SCHEMA),
    ]
    if onboard:
        specs.append(ChannelSpec("true_pose", topic(ifc.SIM_POSE), "foxglove.PoseInFrame",
                                 "the sim's true pose in frame 'arena' (m), beside the estimate"))
    return {s.key: s for s in specs if camera or s.key != "camera"}
