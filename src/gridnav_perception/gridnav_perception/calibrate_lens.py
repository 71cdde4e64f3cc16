"""Calibrate a camera's lens from checkerboard pictures and write its camera_info file (K and D).

    python -m gridnav_perception.calibrate_lens SOURCE [SOURCE ...] --board 9x6 --square 0.025
                                                [--out camera_info.yaml] [--name arena_camera]
                                                [--k-coefficients 2] [--views 30] [--save-views DIR]
    python -m gridnav_perception.calibrate_lens --make-board board.png --board 9x6 --square 0.025

SOURCE: pictures (png, jpg, ...), folders of them, video files, or a camera
(``/dev/video0`` or an index such as ``0``), read until ``--views`` different
views of the board have been seen. ``--board`` is the board's inner corners
(squares less one each way: a board of 10 x 7 squares is ``9x6``) and
``--square`` the side of one printed square in metres (measure the print). The
board is found in each picture (OpenCV's ``findChessboardCorners``, refined by
``cornerSubPix``); of the pictures where it is found, those that show it
where no kept view did are kept, and ``calibrateCamera`` fits K and D to
them, as ROS's ``camera_calibration`` does. The result is written in
camera_info_manager's YAML format (``--out``, default ``camera_info.yaml``):
perception's ``camera_info_file`` and the camera node's, one file for both.

Prints the RMS reprojection error (under 0.5 px is good; above 1 px means a
blurred or bent board or a wrong ``--board``), K, D and how much of the frame
the board's corners covered. Exit status: 0 written, 1 too few views of the
board, 2 bad input.

``--make-board FILE`` writes a board to print instead (a PNG at 300 dots per
inch: printed at 100% its squares are ``--square`` wide; measure them anyway).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from gridnav_core import camera_info

from .lens import K_COEFFICIENTS, MIN_VIEWS, ViewPicker, calibrate, find_board, parse_board

PICTURES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm"}


def frames(sources: list[str], every: int):
    """(label, BGR frame) of every picture, every ``every``-th frame of each video, and a camera's frames."""
    for source in sources:
        path = Path(source)
        if source.isdigit() or source.startswith("/dev/video"):
            capture = cv2.VideoCapture(int(source) if source.isdigit() else source)
            if not capture.isOpened():
                raise ValueError(f"cannot open the camera {source}")
            yield from _video(capture, source, 1)
        elif path.is_dir():
            for item in sorted(p for p in path.iterdir() if p.suffix.lower() in PICTURES):
                yield str(item), _picture(item)
        elif not path.exists():
            raise ValueError(f"{source}: no such file or folder")
        elif path.suffix.lower() in PICTURES:
            yield source, _picture(path)
        else:
            capture = cv2.VideoCapture(source)
            if not capture.isOpened():
                raise ValueError(f"{source}: neither a picture nor a video OpenCV can read")
            yield from _video(capture, source, every)


def _picture(path: Path):
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f"cannot read a picture from {path}")
    return image


def _video(capture, label: str, every: int):
    index = 0
    try:
        while True:
            ok, frame = capture.read()
            if not ok:
                return
            if index % every == 0:
                yield f"{label} frame {index}", frame
            index += 1
    finally:
        capture.release()


def make_board(path: str, pattern: tuple[int, int], square_m: float, dpi: int = 300) -> tuple[int, int]:
    """Write a printable board of ``pattern`` inner corners, squares ``square_m`` wide at ``dpi``, with a white
    border a square wide; returns its size in pixels."""
    square = max(8, int(round(square_m / 0.0254 * dpi)))
    cols, rows = pattern[0] + 1, pattern[1] + 1
    board = np.full(((rows + 2) * square, (cols + 2) * square), 255, np.uint8)
    for r in range(rows):
        for c in range(cols):
            if (r + c) % 2 == 0:
                board[(r + 1) * square:(r + 2) * square, (c + 1) * square:(c + 2) * square] = 0
    if not cv2.imwrite(path, board):
        raise ValueError(f"cannot write {path}")
    return board.shape[1], board.shape[0]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gridnav_perception.calibrate_lens",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("sources", nargs="*", metavar="SOURCE",
                        help="pictures, folders of pictures, video files, or a camera (/dev/video0, 0)")
    parser.add_argument("--board", required=True, help="inner corners COLSxROWS, e.g. 9x6 for 10 x 7 squares")
    parser.add_argument("--square", required=True, type=float, help="side of one square, metres (e.g. 0.025)")
    parser.add_argument("--out", default="camera_info.yaml", help="camera_info YAML file to write")
    parser.add_argument("--name", default="arena_camera", help="camera_name in the file")
    parser.add_argument("--k-coefficients", type=int, default=2, choices=sorted(K_COEFFICIENTS),
                        help="radial terms fitted: 2 (k1, k2, as ROS's default), 3, or 6 (rational_polynomial)")
    parser.add_argument("--views", type=int, default=40, help="stop after this many different views (a camera)")
    parser.add_argument("--every", type=int, default=5, help="of a video, look at every N-th frame")
    parser.add_argument("--save-views", metavar="DIR", help="write each kept view here with its corners drawn")
    parser.add_argument("--make-board", metavar="FILE", help="write a board to print (PNG, 300 dpi) and stop")
    args = parser.parse_args(argv)
    try:
        pattern = parse_board(args.board)
        if args.make_board:
            if not args.square > 0:
                raise ValueError("--square must be positive")
            w, h = make_board(args.make_board, pattern, args.square)
            print(f"wrote {args.make_board}: {w}x{h} pixels at 300 dpi ({w / 300 * 25.4:.0f} x {h / 300 * 25.4:.0f} "
                  f"mm); print it at 100% (no fitting to the page), glue it flat, and measure a square")
            return 0
        if not args.sources:
            raise ValueError("give the pictures, a video or a camera (SOURCE), or --make-board FILE")
        if not args.square > 0 or args.views < MIN_VIEWS or args.every < 1:
            raise ValueError("--square must be positive, --views at least {MIN_VIEWS} and --every at least 1"
                             .format(MIN_VIEWS=MIN_VIEWS))
        views, size, picker, looked = [], None, None, 0
        for label, frame in frames(args.sources, args.every):
            looked += 1
            if size is None:
                size = (frame.shape[1], frame.shape[0])
                picker = ViewPicker(*size)
            elif (frame.shape[1], frame.shape[0]) != size:
                raise ValueError(f"{label} is {frame.shape[1]}x{frame.shape[0]}, the first picture "
                                 f"{size[0]}x{size[1]}: calibrate one size (the size the camera streams)")
            corners = find_board(frame, pattern)
            if corners is None:
                print(f"{label}: no {args.board} board")
                continue
            if not picker.offer(corners):
                print(f"{label}: board found, a view like one kept already")
                continue
            views.append(corners)
            print(f"{label}: board found, kept (view {len(views)})")
            if args.save_views:
                out = Path(args.save_views)
                out.mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(out / f"view{len(views):03d}.png"),
                            cv2.drawChessboardCorners(frame.copy(), pattern, corners, True))
            if len(views) >= args.views:
                break
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if size is None:
        print("error: no pictures", file=sys.stderr)
        return 2
    if len(views) < MIN_VIEWS:
        print(f"only {len(views)} different views of the board in {looked} pictures; at least {MIN_VIEWS} are "
              f"needed (20 or more, the board tilted and near every edge of the picture, fit far better). Is "
              f"--board {args.board} the board's inner corners (squares less one each way)?", file=sys.stderr)
        return 1
    result = calibrate(views, pattern, args.square, size[0], size[1], args.k_coefficients, args.name)
    for line in result.report():
        print(line)
    command = "python -m gridnav_perception.calibrate_lens " + " ".join(argv if argv is not None else sys.argv[1:])
    path = camera_info.write(args.out, result.info,
                             f"{args.name}: {result.views} views of a {args.board} board of {args.square:g} m "
                             f"squares, RMS reprojection error {result.rms_px:.3f} px\nwritten by: {command}")
    print(f"wrote {path}: give it to perception (camera_info_file: {path}) and to the camera node "
          f"(-p camera_info_file:={path})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
