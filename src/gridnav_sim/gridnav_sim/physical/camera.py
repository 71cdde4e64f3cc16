"""The overhead camera's imperfections, applied to rendered frames. Pure numpy + OpenCV, no ROS.

:class:`CameraModel` turns a clean frame (of :class:`~gridnav_sim.scene.SceneRenderer`,
which draws the camera's geometry: its height, tilt and lens; by default the
arena's plan, :class:`~gridnav_sim.render.ArenaRenderer`)
into what a real camera above the arena would deliver, in the order light
goes through: the scene (now and then one of the robot's markers is not seen:
glare, a hand), the lighting (brightness offset and contrast gain drifting
slowly, an Ornstein-Uhlenbeck process with correlation time
``drift_time_s``), the lens (Gaussian blur) and the sensor (Gaussian noise per
pixel and channel). Parameters: ``camera:`` of ``config/arena.yaml``;
``grid`` changes nothing.

Sensor noise is drawn ahead into a small bank of noise images a little larger
than the frame; each frame adds a randomly placed window of one of them. That
costs about a millisecond per 640x512 frame instead of ten for fresh
Gaussian draws, and a window at a random offset is as good as new noise for
anything that looks at single frames.

:class:`FrameEffects` are what a webcam adds on top, per frame, all off by
default (the sim's frames do not use them; ``bench/perception_robustness.py``
does): light falling off across the picture (a gradient and vignetting), a
glare spot, more sensor noise, and the camera's own processing (lower colour
saturation, JPEG compression). With ``effects=None`` nothing of it runs and no
random number is drawn for it, so the frames of a seed stay what they were.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Mapping, NamedTuple, Sequence

import cv2
import numpy as np

from gridnav_core import config as _config

from ..arena import WORLDS
from ..render import Disc
from .robot import ARENA_FILE

_BANK = 4     # noise images in the bank
_PAD = 48     # pixels of slack around the frame for the random window


class CameraNoiseError(_config.ConfigError):
    pass


@dataclass(frozen=True)
class CameraNoise:
    noise_sigma: float         # grey levels: sd of the sensor noise
    blur_sigma_px: float       # pixels: sd of the Gaussian blur
    brightness_sd: float       # grey levels: stationary sd of the brightness offset
    contrast_sd: float         # 1: stationary sd of the contrast gain around 1
    drift_time_s: float        # s: correlation time of the lighting drift
    marker_miss_prob: float    # per frame: one marker not seen

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise CameraNoiseError(f"camera {f.name} must be a finite number >= 0, got {value!r}")
        if self.drift_time_s <= 0:
            raise CameraNoiseError(f"camera drift_time_s must be positive, got {self.drift_time_s}")
        if self.marker_miss_prob > 1:
            raise CameraNoiseError(f"camera marker_miss_prob must be a probability (0..1), got {self.marker_miss_prob}")

    @classmethod
    def from_config(cls, world: str, cfg: Mapping | None = None, **overrides) -> "CameraNoise":
        if world not in WORLDS:
            raise ValueError(f"unknown world {world!r}; expected one of {', '.join(WORLDS)}")
        cfg = _config.load(ARENA_FILE) if cfg is None else cfg
        try:
            values = dict(cfg["camera"][world])
        except (KeyError, TypeError):
            raise CameraNoiseError(f"{_config.config_path(ARENA_FILE)} has no camera.{world} section") from None
        names = {f.name for f in fields(cls)}
        if set(values) - names or names - set(values) - set(overrides):
            raise CameraNoiseError(f"camera.{world} in {ARENA_FILE}: unknown {sorted(set(values) - names)}, "
                                   f"missing {sorted(names - set(values) - set(overrides))}")
        values.update(overrides)
        return cls(**values)

    @property
    def is_ideal(self) -> bool:
        return (self.noise_sigma == 0 and self.blur_sigma_px == 0 and self.brightness_sd == 0
                and self.contrast_sd == 0 and self.marker_miss_prob == 0)


def marker_discs(renderer, x: float, y: float, heading: float) -> tuple[Disc, Disc]:
    """The (front, rear) marker discs ``renderer`` draws for a robot at (x, y, heading): a plan's
    (:class:`~gridnav_sim.render.ArenaRenderer`) or a 3-D scene's (:class:`~gridnav_sim.scene.SceneRenderer`)."""
    return renderer.marker_discs(x, y, heading)


@dataclass(frozen=True)
class FrameEffects:
    """A webcam's departures for one frame, beyond :class:`CameraNoise` (defaults: none)."""

    gradient: float = 0.0          # light's relative change from the frame's centre to its edge, along gradient_deg
    gradient_deg: float = 0.0      # direction the light grows towards, degrees in the image (0 right, 90 down)
    vignetting: float = 0.0        # relative loss of light in the frame's corners (grows with the squared radius)
    glare_peak: float = 0.0        # an additive white spot's peak, as a fraction of full scale (0..1)
    glare_uv: tuple[float, float] = (0.0, 0.0)   # the spot's centre, pixels
    glare_fwhm_px: float = 0.0     # the spot's width at half its peak, pixels
    noise_sigma: float = 0.0       # more Gaussian sensor noise, grey levels, drawn fresh each frame
    saturation: float = 1.0        # the camera's colour processing: saturation factor (1: unchanged)
    jpeg_quality: int = 0          # JPEG compression quality 1..100 (0: none)

    def __post_init__(self):
        for name in ("gradient", "vignetting", "glare_peak", "glare_fwhm_px", "noise_sigma", "saturation"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"frame effect {name} must be a finite number >= 0, got {value!r}")
        if self.gradient >= 1 or self.vignetting >= 1:
            raise ValueError(f"gradient and vignetting must be below 1, got {self.gradient}, {self.vignetting}")
        if not (isinstance(self.jpeg_quality, int) and 0 <= self.jpeg_quality <= 100):
            raise ValueError(f"jpeg_quality must be an integer 0..100 (0: none), got {self.jpeg_quality!r}")

    @property
    def lights(self) -> bool:
        return bool(self.gradient or self.vignetting or (self.glare_peak and self.glare_fwhm_px))


_GRIDS: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}


def _pixel_grid(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """(v, u) pixel coordinates of an h x w frame, float32, cached per size."""
    if (h, w) not in _GRIDS:
        _GRIDS.clear()
        _GRIDS[(h, w)] = tuple(np.mgrid[0:h, 0:w].astype(np.float32))
    return _GRIDS[(h, w)]


def _lit(frame: np.ndarray, e: FrameEffects) -> np.ndarray:
    """The scene's light across the frame: a gain (gradient, vignetting) and an additive glare spot."""
    h, w = frame.shape[:2]
    v, u = _pixel_grid(h, w)
    du, dv = (u - w / 2.0) / (w / 2.0), (v - h / 2.0) / (h / 2.0)
    a = math.radians(e.gradient_deg)
    gain = 1.0 + e.gradient * (math.cos(a) * du + math.sin(a) * dv)
    if e.vignetting:
        gain *= 1.0 - e.vignetting * (du * du + dv * dv) / 2.0
    out = frame.astype(np.float32) * gain[:, :, None]
    if e.glare_peak and e.glare_fwhm_px:
        sigma = e.glare_fwhm_px / (2.0 * math.sqrt(2.0 * math.log(2.0)))
        r2 = (u - e.glare_uv[0]) ** 2 + (v - e.glare_uv[1]) ** 2
        out += (255.0 * e.glare_peak * np.exp(-r2 / (2.0 * sigma * sigma)))[:, :, None]
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def _processed(frame: np.ndarray, e: FrameEffects) -> np.ndarray:
    """The camera's processing of an RGB frame: saturation, then JPEG compression."""
    out = frame
    if e.saturation != 1.0:
        f = out.astype(np.float32)
        luma = f @ np.array([0.299, 0.587, 0.114], np.float32)
        out = np.clip(luma[:, :, None] + e.saturation * (f - luma[:, :, None]) + 0.5, 0, 255).astype(np.uint8)
    if e.jpeg_quality:
        ok, data = cv2.imencode(".jpg", np.ascontiguousarray(out[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, e.jpeg_quality])
        out = np.ascontiguousarray(cv2.imdecode(data, cv2.IMREAD_COLOR)[:, :, ::-1])
    return out


class FrameInfo(NamedTuple):
    brightness: float
    contrast: float
    missed: str | None   # "front", "rear" or None


class CameraModel:
    """Applies :class:`CameraNoise` to frames, reproducibly from ``seed``."""

    def __init__(self, noise: CameraNoise, seed=None):
        self.noise = noise
        self._rng = np.random.default_rng(seed)
        self.brightness = 0.0
        self.contrast = 1.0
        self._bank: np.ndarray | None = None
        self._unit_bank: np.ndarray | None = None    # for FrameEffects.noise_sigma
        self.last = FrameInfo(0.0, 1.0, None)

    def _noise_bank(self, shape) -> np.ndarray:
        h, w, ch = shape
        if self._bank is None or self._bank.shape[1:] != (h + _PAD, w + _PAD, ch):
            draw = self._rng.normal(0.0, self.noise.noise_sigma, (_BANK, h + _PAD, w + _PAD, ch))
            self._bank = np.round(draw).astype(np.int16)
        return self._bank

    def apply(self, frame: np.ndarray, dt: float = 0.0, markers: Sequence[Disc] = (),
              body_rgb: Sequence[int] = (60, 60, 60), effects: FrameEffects | None = None) -> np.ndarray:
        """A degraded copy of ``frame`` (H x W x 3 uint8, RGB); ``dt``: seconds since the last frame.

        ``markers`` are the robot's (front, rear) discs (:func:`marker_discs`);
        a missed marker is painted over with ``body_rgb``. ``effects``: a
        webcam's extras for this frame, in the order light meets them: the
        scene's light and glare first, then the drift, the lens and the sensor
        as without them, the extra sensor noise, and the camera's processing last.
        """
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"expected an H x W x 3 uint8 frame, got {frame.dtype} {frame.shape}")
        n = self.noise
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"dt must be a number of seconds >= 0, got {dt!r}")
        missed = None
        out = frame
        if n.marker_miss_prob > 0 and markers and self._rng.random() < n.marker_miss_prob:
            which = int(self._rng.integers(len(markers)))
            missed = ("front", "rear")[which] if len(markers) == 2 else str(which)
            out = frame.copy()
            d = markers[which]
            cv2.circle(out, (int(round(d.u)), int(round(d.v))), int(math.ceil(d.radius)),
                       tuple(int(c) for c in body_rgb), -1, cv2.LINE_AA)
        if effects is not None and effects.lights:
            out = _lit(out, effects)
        if n.brightness_sd > 0 or n.contrast_sd > 0:
            # Ornstein-Uhlenbeck: exact update over dt, stationary sd as configured.
            a = math.exp(-dt / n.drift_time_s)
            b = math.sqrt(max(1.0 - a * a, 0.0))
            zb, zc = self._rng.standard_normal(2)
            self.brightness = a * self.brightness + n.brightness_sd * b * float(zb)
            self.contrast = 1.0 + a * (self.contrast - 1.0) + n.contrast_sd * b * float(zc)
            gain = max(self.contrast, 0.05)
            # Contrast about mid-grey, then the offset: gain * (p - 128) + 128 + brightness.
            out = cv2.addWeighted(out, gain, out, 0.0, 128.0 * (1.0 - gain) + self.brightness)
        if n.blur_sigma_px > 0:
            out = cv2.GaussianBlur(out, (0, 0), n.blur_sigma_px)
        if n.noise_sigma > 0:
            h, w, _ = out.shape
            bank = self._noise_bank(out.shape)
            k = int(self._rng.integers(_BANK))
            dy, dx = (int(v) for v in self._rng.integers(0, _PAD + 1, 2))
            out = cv2.add(out, bank[k, dy:dy + h, dx:dx + w], dtype=cv2.CV_8U)
        if effects is not None:
            if effects.noise_sigma > 0:
                # as the sensor noise above: a random window of noise drawn once (unit sd, float)
                h, w, ch = out.shape
                if self._unit_bank is None or self._unit_bank.shape != (h + _PAD, w + _PAD, ch):
                    self._unit_bank = self._rng.standard_normal((h + _PAD, w + _PAD, ch), dtype=np.float32)
                dy, dx = (int(v) for v in self._rng.integers(0, _PAD + 1, 2))
                noise = self._unit_bank[dy:dy + h, dx:dx + w] * np.float32(effects.noise_sigma)
                out = np.clip(out + noise + 0.5, 0, 255).astype(np.uint8)
            out = _processed(out, effects)
        if out is frame:
            out = frame.copy()
        self.last = FrameInfo(self.brightness, self.contrast, missed)
        return out
