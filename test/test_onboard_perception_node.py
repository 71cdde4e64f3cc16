"""The onboard_perception node with bad input: one line each, no traceback, no observation; good input
after it is observed again (the node kept running)."""

import numpy as np
import pytest
from sensor_msgs.msg import Image

from gridnav_core import image, interfaces as ifc
from gridnav_sim.onboard_view import OnboardRenderer, camera_info_message
from gridnav_core.gridworld import GridSpec
from launch_harness import NodeProcess

pytestmark = [pytest.mark.ros]


def frame_message(rgb) -> Image:
    msg = Image()
    image.fill(msg, np.ascontiguousarray(rgb[:, :, ::-1]), "bgr8")
    return msg


def test_bad_camera_info_frames_and_a_stopped_camera_are_one_line_each(domain_id, probe):
    view = OnboardRenderer(GridSpec.from_config())
    good = frame_message(view.render(4.5, 6.5, 0.0, [(4, 4)]))
    node = NodeProcess("onboard_perception", domain_id=domain_id)
    try:
        probe.subscribe(ifc.ONBOARD_OBSERVATION)
        frames = probe.publisher(ifc.ONBOARD_IMAGE)
        infos = probe.publisher(ifc.ONBOARD_CAMERA_INFO)
        probe.wait_for_subscriber(frames)
        frames.publish(good)                                            # no camera_info yet
        node.wait_for_output(r"a frame but no camera_info on onboard/camera_info.*the robot stays stopped")
        bad = camera_info_message(view.camera_info())
        bad.k = [0.0] * 9
        infos.publish(bad)
        node.wait_for_output(r"camera_info K is not a camera matrix")
        infos.publish(camera_info_message(view.camera_info()))
        node.wait_for_output(r"camera_info: 640x480")
        frames.publish(frame_message(np.zeros((240, 320, 3), np.uint8)))
        node.wait_for_output(r"a 320x240 frame, but camera_info says 640x480")
        assert not probe.messages("/onboard/observation")               # nothing observed from bad input
        frames.publish(good)
        grid = probe.wait_for("/onboard/observation", timeout=10)
        assert grid.header.frame_id == "base_link" and 100 in grid.data and 0 in grid.data and -1 in grid.data
        node.wait_for_output(r"no frame on /onboard/image_raw for [\d.]+ s: has the camera stopped\?", timeout=15)
        assert node.alive() and "Traceback" not in node.output()
    finally:
        node.stop()
