"""`chaincatch camera`: the overhead camera that finds every robot's ArUco marker.

    chaincatch camera --source 0 --robots robots.toml --width 16 --height 9 --game G
        films the arena (a device index, a video file, a stream URL, or `synthetic`: the
        emulated robots' true poses, filmed by the renderer) and publishes each frame's
        poses on chaincatch/G/camera/poses and a few images a second on .../camera/image
    chaincatch camera --source run.mp4 --robots robots.toml --width 16 --height 9 --json
        reads a recording to its end: one JSON line a frame, no Zenoh
    chaincatch camera calibrate IMAGE... --out lens.json
        the lens from photographs (or a video) of a ChArUco board; `--calibration lens.json`
    chaincatch camera markers --robots robots.toml --width 16 --height 9 --out sheet.pdf
        the marker sheet to print (or `--charuco`: the ChArUco board)

docs/camera.md tells how to print, mount and calibrate, and what happens when it fails.
"""

from __future__ import annotations

import argparse
import glob
import logging
import queue
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from chaincatch.camera.detect import (
    DEFAULT_DICTIONARY,
    UNDISTORT,
    CameraSetup,
    Detector,
    dictionary_id,
)
from chaincatch.camera.lens import Board, Lens, calibrate, load_lens, save_lens
from chaincatch.camera.live import LiveSettings, Source, Tracker, offline, run_live
from chaincatch.camera.sheet import labels, write_board, write_sheet
from chaincatch.camera.sources import SYNTHETIC, SyntheticSource, VideoSource
from chaincatch.camera.synthetic import CLEAN, ROUGH
from chaincatch.checks import in_range, integer, new_file, number
from chaincatch.defaults import DEFAULT_ENDPOINT
from chaincatch.errors import ConfigError
from chaincatch.gateway.config import load_radio_config
from chaincatch.node_options import add_node_options, setup_logging

log = logging.getLogger("chaincatch.camera")
LOOKS = {"clean": CLEAN, "rough": ROUGH}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "camera",
        help="the overhead camera: every robot's position, cell and heading from ArUco markers",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--source",
        metavar="SRC",
        help="a camera's device index (0), a video file, a stream URL, or 'synthetic'",
    )
    add_arena_options(p)
    p.add_argument("--calibration", metavar="FILE", help="the lens file of `camera calibrate`")
    p.add_argument(
        "--undistort",
        choices=UNDISTORT,
        default="points",
        help="with --calibration: undistort the markers' corners (default) or whole frames "
        "before detecting (docs/camera.md)",
    )
    p.add_argument(
        "--marker-height",
        type=number(low=0, high=999),
        default=0.0,
        metavar="CELLS",
        help="with --calibration: the robots' markers' height above the floor, in cells "
        "(corrects the parallax; default 0)",
    )
    p.add_argument("--json", action="store_true", help="one JSON line a frame on stdout, no Zenoh")
    p.add_argument(
        "--image-rate",
        type=number(above=0, high=60),
        default=4.0,
        metavar="HZ",
        help="images published a second, detections drawn (default 4)",
    )
    synthetic = p.add_argument_group("--source synthetic")
    synthetic.add_argument(
        "--fps", type=number(above=0, high=240), default=15.0, help="frames a second (default 15)"
    )
    synthetic.add_argument(
        "--look",
        choices=sorted(LOOKS),
        default="rough",
        help="clean or rough frames (default rough)",
    )
    synthetic.add_argument("--seed", type=integer(0), default=0, help="the renderer's seed")
    synthetic.add_argument(
        "--frame-size",
        type=FRAME_SIZE,
        default=CLEAN.size,
        metavar="WxH",
        help="the synthetic camera's pixels (default 1280x720; a robot's marker needs about "
        "25 of them a side: see docs/camera.md)",
    )
    synthetic.add_argument(
        "--marker-cells",
        type=number(above=0, high=10),
        default=CLEAN.marker_cells,
        metavar="CELLS",
        help=f"a robot's marker's side in cells (default {CLEAN.marker_cells:g})",
    )
    add_node_options(p, join_timeout=False)
    from chaincatch.protocol.zconfig import add_zenoh_options

    add_zenoh_options(p)
    actions = p.add_subparsers(dest="action", metavar="[calibrate | markers]")
    add_calibrate(actions)
    add_markers(actions)
    p.set_defaults(func=run)


def add_arena_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robots", metavar="FILE", help="the robot file (each robot's `marker = N`)")
    p.add_argument(
        "--width", type=integer(1, 65_535), metavar="W", help="the arena's width in cells"
    )
    p.add_argument(
        "--height", type=integer(1, 65_535), metavar="H", help="the arena's height in cells"
    )
    p.add_argument(
        "--dictionary",
        default=DEFAULT_DICTIONARY,
        metavar="NAME",
        help=f"the ArUco dictionary of every marker (default {DEFAULT_DICTIONARY})",
    )


def add_calibrate(actions: Any) -> None:
    c = actions.add_parser(
        "calibrate",
        help="the lens from images of a ChArUco board",
        description="Photograph the printed ChArUco board (`camera markers --charuco`) flat, "
        "whole, from 10 or more angles across the frame; this finds the lens and saves it.",
    )
    c.add_argument(
        "images", nargs="+", metavar="IMAGE", help="images (or glob patterns) or one video file"
    )
    c.add_argument("--out", required=True, metavar="FILE", help="the lens file to write (JSON)")
    c.add_argument("--force", action="store_true", help="replace --out if it exists")
    add_board_options(c)
    c.set_defaults(func=run_calibrate)


def add_board_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--board",
        type=BOARD_SIZE,
        default=(7, 5),
        metavar="COLSxROWS",
        help="the board's squares (default 7x5)",
    )
    p.add_argument(
        "--square",
        type=number(above=0),
        default=40.0,
        metavar="MM",
        help="a square's side (default 40)",
    )
    p.add_argument(
        "--marker-size",
        type=number(above=0),
        default=30.0,
        metavar="MM",
        help="a board marker's side (default 30)",
    )
    p.add_argument(
        "--board-dictionary",
        default=DEFAULT_DICTIONARY,
        metavar="NAME",
        help="the board's dictionary",
    )


def add_markers(actions: Any) -> None:
    m = actions.add_parser("markers", help="the marker sheet to print (PDF or PNG)")
    m.add_argument("--out", required=True, metavar="FILE", help="sheet.pdf or sheet.png")
    m.add_argument("--force", action="store_true", help="replace --out if it exists")
    m.add_argument(
        "--size",
        type=number(above=5, high=180),
        default=50.0,
        metavar="MM",
        help="a marker's side (default 50)",
    )
    m.add_argument(
        "--charuco",
        action="store_true",
        help="write the ChArUco board for `camera calibrate` instead",
    )
    add_board_options(m)
    add_arena_options(m)
    m.set_defaults(func=run_markers)


def size_pair(
    name: str, rule: str, low: int, high: int | None = None
) -> Callable[[str], tuple[int, int]]:
    """An argparse type: two whole numbers written AxB, each in [low, high]; `rule` says
    what to give in the option's own words."""

    def parse(text: str) -> tuple[int, int]:
        first, _, second = text.lower().partition("x")
        if not (first.isdigit() and second.isdigit()) or not (
            in_range(int(first), low, high) and in_range(int(second), low, high)
        ):
            raise argparse.ArgumentTypeError(f"{text!r}: give {rule}")
        return int(first), int(second)

    parse.__name__ = name
    return parse


FRAME_SIZE = size_pair("frame_size", "WxH in pixels, e.g. 1920x1080", 64, 8192)
BOARD_SIZE = size_pair("board_size", "COLSxROWS, e.g. 7x5 (3 or more each)", 3)


def board_of(args: argparse.Namespace) -> Board:
    return Board(args.board, args.square, args.marker_size, dictionary_id(args.board_dictionary))


def setup_of(
    args: argparse.Namespace, lens: Lens | None = None, marker_height: float | None = None
) -> CameraSetup:
    for option in ("robots", "width", "height"):
        if getattr(args, option) is None:
            raise ConfigError(
                f"--{option} is needed: the robot file, the arena's --width and --height in cells"
            )
    robots = load_radio_config(args.robots).robots
    markers = {robot.name: robot.marker for robot in robots if robot.marker is not None}
    blind = [robot.name for robot in robots if robot.marker is None]
    if blind and markers:
        print(f"chaincatch camera: no marker for {', '.join(blind)}: not filmed", file=sys.stderr)
    undistort = getattr(args, "undistort", "points")
    height = getattr(args, "marker_height", 0.0) if marker_height is None else marker_height
    dictionary = dictionary_id(args.dictionary)
    return CameraSetup(args.width, args.height, markers, dictionary, lens, undistort, height)


def run(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)  # warnings always; -v: what happens too
    check_source(args)
    lens = load_lens(args.calibration) if args.calibration else None
    synthetic_source = args.source == SYNTHETIC  # its lens and height come with its renderer
    setup = setup_of(args, lens, 0.0 if synthetic_source else None)
    source: Source
    if synthetic_source:
        source, setup = synthetic_camera(args, setup, lens)
    else:
        source = VideoSource(args.source, pace=not args.json)
    cv2.setNumThreads(1)  # one core a camera (bench/bench_camera.py)
    tracker = Tracker(Detector(setup))
    with source:
        if args.json:
            return print_json(source, tracker)
        return publish(source, tracker, args)


def check_source(args: argparse.Namespace) -> None:
    """A --source is given, and the synthetic one is not asked for --json."""
    if args.source is None:
        raise ConfigError(
            "--source is needed: a device index (0), a video file, a stream URL or 'synthetic'"
        )
    if args.source == SYNTHETIC and args.json:
        raise ConfigError(
            "--source synthetic films the emulated radio's poses over Zenoh: it has no --json"
        )


def synthetic_camera(
    args: argparse.Namespace, setup: CameraSetup, lens: Lens | None
) -> tuple[SyntheticSource, CameraSetup]:
    """The synthetic source with --look and its sizes, and the setup that films it:
    without --calibration, the renderer's own lens (what a perfect calibration finds)."""
    look = replace(
        LOOKS[args.look],
        size=args.frame_size,
        marker_cells=args.marker_cells,
        robot_cells=max(CLEAN.robot_cells, 1.9 * args.marker_cells),
        marker_height=args.marker_height,
    )
    synthetic = SyntheticSource(args.width, args.height, setup.markers, look, args.seed, args.fps)
    own = lens or synthetic.renderer.lens
    return synthetic, replace(setup, lens=own, marker_height=args.marker_height)


def print_json(source: Source, tracker: Tracker) -> int:
    assert isinstance(source, VideoSource)
    if source.is_file and not Path(source.spec).is_file():
        raise ConfigError(f"--source {source.spec}: no such file")
    for line in offline(source, tracker):
        print(line, flush=not source.is_file)
    return 0


def publish(source: Source, tracker: Tracker, args: argparse.Namespace) -> int:
    from chaincatch.protocol.transport import Inbox, ignore_signals, stop_on_signals
    from chaincatch.protocol.zconfig import build_config, options_from_args
    from chaincatch.protocol.zenoh_transport import ZenohTransport

    inbox: Inbox = queue.SimpleQueue()
    stop_on_signals(inbox)
    network = options_from_args(args)
    zconfig = build_config(network.with_defaults(connect=[DEFAULT_ENDPOINT]))
    settings = LiveSettings(args.game, image_period=1.0 / args.image_rate)
    with ZenohTransport.open(zconfig, retry_for=5.0) as transport:
        print(
            f"chaincatch camera: game {args.game}, {len(tracker.detector.setup.markers)} robot(s), source {source.spec}",
            file=sys.stderr,
            flush=True,
        )
        try:
            return run_live(source, tracker, transport, inbox, settings)
        finally:
            ignore_signals()


def images_of(patterns: list[str]) -> list[np.ndarray]:
    paths = [Path(p) for pattern in patterns for p in (sorted(glob.glob(pattern)) or [pattern])]
    images: list[np.ndarray] = []
    for path in paths:
        if not path.exists():
            raise ConfigError(f"{path}: no such image")
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if image is None:  # not an image: a video, every frame
            video = VideoSource(str(path))
            while (frame := video.read()) is not None:
                images.append(frame)
            if video.frames == 0:
                raise ConfigError(f"{path}: neither an image nor a video OpenCV can read")
            continue
        images.append(image)
    return images


def run_calibrate(args: argparse.Namespace) -> int:
    new_file(args.out, "--out", args.force)  # a lens measured before is not lost
    lens = calibrate(board_of(args), images_of(args.images))
    save_lens(lens, args.out)
    print(
        f"chaincatch camera: lens saved to {args.out} (RMS reprojection error {lens.error_px:.2f} px)",
        file=sys.stderr,
    )
    return 0


def run_markers(args: argparse.Namespace) -> int:
    new_file(args.out, "--out", args.force)
    if args.charuco:
        write_board(args.out, board_of(args))
        print(f"chaincatch camera: ChArUco board written to {args.out}", file=sys.stderr)
        return 0
    setup = setup_of(args)
    entries = labels(setup.width, setup.height, setup.markers)
    pages = write_sheet(args.out, setup.dictionary, entries, args.size)
    print(
        f"chaincatch camera: {len(entries)} markers on {pages} page(s) in {args.out}",
        file=sys.stderr,
    )
    return 0
