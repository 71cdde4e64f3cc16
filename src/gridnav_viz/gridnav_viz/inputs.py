"""The graph's topics the live views read, and what each message becomes (no rclpy import).

The viz node and the console subscribe to the same topics the same way: a callback stores
``(kind, convert(msg), time)`` and the node's timer feeds it, in order of arrival, to
:func:`apply` (the view's model, :class:`gridnav_viz.scene.VizModel`). Topic names, types and
QoS come from :mod:`gridnav_core.interfaces`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from gridnav_core import interfaces as ifc

from .scene import VizModel


@dataclass(frozen=True)
class Input:
    kind: str
    topic: ifc.Topic
    convert: Callable[[Any], Any]   # the message to what the model is fed (plain values)


#: What every view reads (in this order the viz node subscribes).
VIEWED = (
    Input("state", ifc.GRID_STATE, lambda m: m),
    Input("pose", ifc.ROBOT_POSE, lambda m: (m.x, m.y, m.theta)),
    Input("action", ifc.ACTION, lambda m: m.data),
    Input("q_values", ifc.Q_VALUES, lambda m: (list(m.data), [d.label for d in m.layout.dim])),
    Input("agent_episode", ifc.AGENT_EPISODE, lambda m: m.data),
    Input("sim_episode", ifc.SIM_EPISODE, lambda m: m.data),
    Input("status", ifc.FIREBIRD_STATUS, lambda m: m.data),
)
#: What a view of the on-board graph reads instead (``onboard``): the mapper's state (what the
#: robot knows) for the grid state, its map, and the sim's true pose beside the estimate.
ONBOARD_VIEWED = (
    Input("onboard_state", ifc.ONBOARD_GRID_STATE, lambda m: m),
    Input("map", ifc.MAP, lambda m: (int(m.info.width), int(m.info.height), list(m.data))),
    Input("true_pose", ifc.SIM_POSE, lambda m: (m.x, m.y, m.theta)),
    *(i for i in VIEWED if i.kind != "state"),
)
EPISODE_KINDS = ("agent_episode", "sim_episode")


def viewed(onboard: bool = False) -> tuple[Input, ...]:
    return ONBOARD_VIEWED if onboard else VIEWED


def apply(model: VizModel, kind: str, payload, t: float) -> dict | None:
    """Feed one stored message to ``model``; an episode's record is returned (the others: None).

    Raises ValueError (StateError, InputError) for a message the view cannot show.
    """
    spec = model.spec
    if kind == "state":
        model.on_state(ifc.read_state(payload, spec.rows, spec.cols, spec.bits_per_cell), t)
    elif kind == "onboard_state":
        model.on_onboard_state(ifc.read_state(payload, spec.rows, spec.cols, model.onboard.bits_per_cell), t)
    elif kind == "map":
        model.on_map(*payload)
    elif kind == "true_pose":
        model.on_true_pose(*payload)
    elif kind == "pose":
        model.on_pose(*payload, t)
    elif kind == "action":
        model.on_action(payload)
    elif kind == "q_values":
        model.on_q_values(*payload)
    elif kind in EPISODE_KINDS:
        return model.on_episode(kind, payload)
    elif kind == "status":
        model.on_status(payload)
    else:
        raise KeyError(f"no view input of kind {kind!r}")
    return None
