"""The camera driver's pure logic (gridnav_perception.camera): sources, retries, pacing, frames.

The reader is driven step by step with a fake clock and fake captures, so a dropped camera,
a file that ends and a source that comes back are played out exactly, without a device.
"""

import subprocess
import sys
import threading

import cv2
import numpy as np
import pytest

from gridnav_core.camera_info import CameraInfo
from gridnav_perception import camera
from gridnav_perception.camera import (CONNECTING, DEVICE, ENDED, FILE, STREAM, STREAMING, CameraReader,
                                       CaptureSettings, FramePacer, Link, SourceError, parse_source)


# ------------------------------------------------------------------ sources
@pytest.mark.parametrize("text, kind, target, label", [
    ("0", DEVICE, 0, "/dev/video0"),
    ("/dev/video2", DEVICE, "/dev/video2", "/dev/video2"),
    (" /dev/v4l/by-id/usb-cam ", DEVICE, "/dev/v4l/by-id/usb-cam", "/dev/v4l/by-id/usb-cam"),
    ("arena.avi", FILE, "arena.avi", "arena.avi"),
    ("file:///tmp/arena.mp4", FILE, "/tmp/arena.mp4", "/tmp/arena.mp4"),
    ("rtsp://192.168.1.20:8554/arena", STREAM, "rtsp://192.168.1.20:8554/arena", "rtsp://192.168.1.20:8554/arena"),
    ("rtsp://admin:secret@cam/live", STREAM, "rtsp://admin:secret@cam/live", "rtsp://admin:***@cam/live"),
])
def test_sources_are_told_apart(text, kind, target, label):
    source = parse_source(text)
    assert (source.kind, source.target, source.label) == (kind, target, label)
    assert source.retried == (kind != FILE)


def test_a_source_that_names_nothing_is_refused_by_name(tmp_path):
    with pytest.raises(SourceError, match="source is empty; give a camera"):
        parse_source("  ")
    missing = parse_source(str(tmp_path / "arena.avi"))
    with pytest.raises(SourceError, match=r"arena.avi: no such file \(a camera is /dev/videoN"):
        camera.check_file(missing)
    with pytest.raises(SourceError, match="is not a file"):
        camera.check_file(parse_source(str(tmp_path)))
    camera.check_file(parse_source("/dev/video99"))   # devices are not checked: they may come later


def test_a_missing_device_is_named_as_missing():
    assert camera.why_not_opened(parse_source("/dev/video99")).startswith("no such device")
    assert camera.why_not_opened(parse_source("99")).startswith("no such device")
    assert "cannot connect" in camera.why_not_opened(parse_source("rtsp://h/x"))


# ------------------------------------------------------------------ retrying
def test_a_failing_source_is_logged_once_then_on_a_new_reason_or_a_reminder():
    link = Link(parse_source("/dev/video99"), retry_period_s=0.5, remind_s=10.0)
    assert link.due(0.0)
    line = link.open_failed(0.0, "no such device")
    assert line == "cannot open /dev/video99: no such device; retrying every 0.5 s"
    assert not link.due(0.4) and link.due(0.5) and link.wait(0.2) == pytest.approx(0.3)
    assert [link.open_failed(t, "no such device") for t in (0.5, 1.0, 1.5)] == [None] * 3
    assert link.open_failed(10.0, "no such device") == \
        "still cannot open /dev/video99 (no such device) after 5 attempts; retrying every 0.5 s"
    assert link.open_failed(10.5, "permission denied").startswith("cannot open /dev/video99: permission denied")
    assert link.open_failed(11.0, "permission denied") is None
    assert link.opened(11.5) == "opened /dev/video99 after 7 failed attempt(s)"
    assert (link.state, link.failed_attempts, link.reconnects) == (STREAMING, 0, 0)


def test_a_lost_source_is_retried_at_once_then_every_period_and_counted_when_back():
    link = Link(parse_source("/dev/video0"), retry_period_s=1.0)
    link.opened(0.0)
    line = link.lost(5.0, "no frame could be read")
    assert line == "lost /dev/video0: no frame could be read; reconnecting every 1 s"
    assert link.state == CONNECTING and link.due(5.0)
    # The first failure after a loss is logged: the reason is news again.
    assert link.open_failed(5.0, "no such device").startswith("cannot open /dev/video0: no such device")
    assert not link.due(5.9)
    assert link.opened(6.0) == "reopened /dev/video0 after 1 failed attempt(s)"
    assert link.reconnects == 1


# ------------------------------------------------------------------ pacing
def kept(pacer, arrivals):
    out = []
    for t in arrivals:
        if pacer.due(t):
            pacer.take(t)
            out.append(t)
    return out


def test_a_camera_at_the_rate_keeps_every_frame_despite_jitter():
    jitter = np.random.default_rng(0).uniform(-0.01, 0.01, 100)
    arrivals = [i / 15 + j for i, j in enumerate(jitter)]
    assert len(kept(FramePacer(15.0), arrivals)) == 100


def test_a_faster_camera_is_thinned_to_the_rate_without_drift():
    arrivals = [i / 30 for i in range(300)]          # 10 s at 30 fps
    assert len(kept(FramePacer(15.0), arrivals)) == 150
    arrivals = [i / 20 for i in range(200)]          # 10 s at 20 fps: 15 of each 20 on average
    assert 148 <= len(kept(FramePacer(15.0), arrivals)) <= 151


def test_after_a_stall_the_schedule_restarts_instead_of_bursting():
    pacer = FramePacer(10.0)
    assert kept(pacer, [0.0, 0.1, 0.2]) == [0.0, 0.1, 0.2]
    # Nothing for 2 s, then frames every 10 ms: the first goes out, then one per slot of 0.1 s
    # from it (the first frame within a quarter period of slots 2.3 and 2.4), not a burst.
    assert kept(pacer, [2.2 + 0.01 * i for i in range(25)]) == pytest.approx([2.2, 2.28, 2.38])
    with pytest.raises(ValueError, match="rate_hz must be a positive number"):
        FramePacer(0.0)


# ------------------------------------------------------------------ frames
def test_frames_become_8_bit_bgr_of_the_asked_size():
    grey = np.full((48, 64), 7, np.uint8)
    out = camera.fit_frame(grey)
    assert out.shape == (48, 64, 3) and out.dtype == np.uint8 and (out == 7).all()
    assert camera.fit_frame(np.zeros((48, 64, 4), np.uint8)).shape == (48, 64, 3)
    assert (camera.fit_frame(np.full((4, 4, 3), 0x1234, np.uint16)) == 0x12).all()
    assert camera.fit_frame(np.zeros((48, 64, 3), np.uint8), 32, 16).shape == (16, 32, 3)
    assert camera.fit_frame(np.zeros((48, 64, 3), np.uint8), 32, 0).shape == (24, 32, 3)   # the aspect kept
    assert camera.fit_frame(np.zeros((48, 64, 3), np.uint8), 0, 96).shape == (96, 128, 3)
    with pytest.raises(camera.FrameError, match="float32 pixels"):
        camera.fit_frame(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(camera.FrameError, match="2-channel"):
        camera.fit_frame(np.zeros((4, 4, 2), np.uint8))


def test_camera_info_is_the_files_calibration_at_its_size_and_zeros_otherwise():
    k = (600.0, 0.0, 320.0, 0.0, 610.0, 256.0, 0.0, 0.0, 1.0)
    calibration = CameraInfo(640, 512, k, (0.1, -0.2, 0.0, 0.0, 0.05))
    assert camera.camera_info_fields(calibration, 640, 512) is calibration
    for info in (camera.camera_info_fields(None, 640, 512), camera.camera_info_fields(calibration, 1280, 720)):
        assert info.distortion_model == "plumb_bob" and not any(info.k + info.r + info.p)   # REP 104: uncalibrated
    assert (camera.camera_info_fields(calibration, 1280, 720).width,
            camera.camera_info_fields(calibration, 1280, 720).height) == (1280, 720)


# ------------------------------------------------------------------ the reader, step by step
class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class FakeCapture:
    """Gives ``frames`` pictures, then read() fails (a file's end, or a camera pulled out)."""

    def __init__(self, frames, seekable=True):
        self.frames, self.i, self.seekable, self.released = frames, 0, seekable, False

    def read(self):
        if self.i >= len(self.frames):
            return False, None
        self.i += 1
        return True, self.frames[self.i - 1]

    def set(self, prop, value):
        if prop == cv2.CAP_PROP_POS_FRAMES and self.seekable:
            self.i = int(value)
            return True
        return False

    def release(self):
        self.released = True


def picture(value, shape=(8, 10, 3)):
    return np.full(shape, value, np.uint8)


class Opener:
    """Fails ``fails`` times, then opens the captures given, one per call."""

    def __init__(self, fails, captures):
        self.fails, self.captures, self.calls = fails, list(captures), 0

    def __call__(self, source, settings):
        self.calls += 1
        if self.fails:
            self.fails -= 1
            return None
        return self.captures.pop(0) if self.captures else None


def reader_of(source, opener, clock, capture=None, **settings):
    got = []
    reader = CameraReader(parse_source(source), CaptureSettings(**{"rate_hz": 10.0, **settings}), got.append,
                          opener=opener, clock=clock, capture=capture)
    return reader, got


def texts(reader):
    return [e.text for e in reader.take_events()]


def test_a_device_that_appears_late_and_then_drops_out_is_reconnected():
    clock = Clock()
    first, second = FakeCapture([picture(1), picture(2)]), FakeCapture([picture(3)])
    opener = Opener(2, [first, second])
    reader, got = reader_of("/dev/video99", opener, clock, retry_period_s=1.0)
    for t in (0.0, 1.0):
        clock.t = t
        reader.step()
    assert reader.state == CONNECTING and reader.link.failed_attempts == 2
    assert texts(reader) == ["cannot open /dev/video99: no such device (unplugged? `ls /dev/video*` lists the "
                             "cameras); retrying every 1 s"]   # once, not per attempt
    clock.t = 2.0
    reader.step()
    assert reader.connected and texts(reader) == ["opened /dev/video99 after 2 failed attempt(s)"]
    for t in (2.0, 2.1, 2.2):      # two frames, then the read fails: unplugged
        clock.t = t
        reader.step()
    assert [int(f[0, 0, 0]) for f in got] == [1, 2] and first.released and reader.state == CONNECTING
    lines = texts(reader)
    assert lines[0] == "/dev/video99: 10x8 frames, published at up to 10 per second"
    assert lines[1].startswith("lost /dev/video99: no frame could be read")
    reader.step()                   # reopened at once
    assert reader.connected and reader.link.reconnects == 1
    clock.t = 2.3
    reader.step()
    assert [int(f[0, 0, 0]) for f in got] == [1, 2, 3]
    assert reader.frames == 3 and opener.calls == 4


def test_a_camera_faster_than_the_rate_has_frames_skipped():
    clock = Clock()
    frames = [picture(i) for i in range(30)]
    reader, got = reader_of("0", Opener(0, [FakeCapture(frames)]), clock, rate_hz=10.0)
    reader.step()
    for i in range(30):             # 30 frames in 1 s
        clock.t = i / 30
        reader.step()
    assert len(got) == 10 and reader.frames_read == 30


def test_a_file_plays_at_the_rate_and_loops():
    clock = Clock()
    capture = FakeCapture([picture(1), picture(2), picture(3)])
    reader, got = reader_of("arena.avi", None, clock, capture=capture, rate_hz=10.0, loop=True)
    assert texts(reader) == ["opened arena.avi"] and reader.connected
    for i in range(8):              # one step per slot: a read, or the end of the file
        clock.t = i / 10
        reader.step()
    assert [int(f[0, 0, 0]) for f in got] == [1, 2, 3, 1, 2, 3] and reader.loops == 2
    assert reader.frames_read == len(got)   # a file is read no faster than it is published
    lines = texts(reader)
    assert lines.count("arena.avi: end of the file, playing it again from the start (loop)") == 1


def test_a_file_that_cannot_seek_is_opened_again_at_its_end():
    clock = Clock()
    again = FakeCapture([picture(9)], seekable=False)
    reader, got = reader_of("arena.avi", Opener(0, [again]), clock, capture=FakeCapture([picture(1)], seekable=False))
    for i in range(3):
        clock.t = i / 10
        reader.step()
    assert [int(f[0, 0, 0]) for f in got] == [1, 9] and reader.loops == 1


def test_a_file_that_ends_without_loop_says_so_and_stops():
    clock = Clock()
    reader, got = reader_of("arena.avi", None, clock, capture=FakeCapture([picture(1), picture(2)]), loop=False)
    for i in range(3):
        clock.t = i / 10
        reader.step()
    assert len(got) == 2 and reader.state == ENDED
    assert texts(reader)[-1] == ("arena.avi ended after 2 frames; no more frames are published "
                                 "(loop:=true plays it again)")


def test_a_file_without_a_single_frame_ends_with_an_error_even_when_looping():
    clock = Clock()
    reader, got = reader_of("arena.avi", None, clock, capture=FakeCapture([]), loop=True)
    reader.step()
    assert reader.state == ENDED and not got
    assert texts(reader)[-1] == "arena.avi: no frame could be read from the file; nothing is published"


def test_the_reader_thread_delivers_and_stops():
    arrived = threading.Event()
    reader = CameraReader(parse_source("0"), CaptureSettings(rate_hz=100.0),
                          lambda frame: arrived.set(), opener=Opener(0, [FakeCapture([picture(1)] * 1000)]))
    reader.start()
    try:
        assert arrived.wait(10), "no frame delivered"
    finally:
        assert reader.stop(timeout=5)
    assert reader.frames >= 1


def test_a_video_written_with_mjpg_reads_back(tmp_path):
    """The format the process tests record in: MJPG in AVI, which OpenCV's FFmpeg writes without extra codecs."""
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    assert writer.isOpened()
    for v in (50, 150):
        writer.write(picture(v, (48, 64, 3)))
    writer.release()
    cap = camera.open_capture(parse_source(str(path)), CaptureSettings(rate_hz=10.0))
    assert cap is not None
    ok, frame = cap.read()
    cap.release()
    assert ok and frame.shape == (48, 64, 3) and abs(int(frame.mean()) - 50) <= 3


def test_the_camera_logic_does_not_import_rclpy():
    code = "import sys, gridnav_perception.camera, gridnav_perception.drawing; sys.exit('rclpy' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0
