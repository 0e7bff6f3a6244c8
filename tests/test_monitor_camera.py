"""The camera on the page: observed poses beside the game's cells, and the latest frame.

Over a real router, a session of our own publishes a game's monitor frames and what the
overhead camera would (`ObservedPoses` on camera/poses, `CameraImage` on camera/image):
the page shows where each robot was seen, marks a robot seen a cell or more off its game
cell, and shows the camera's JPEG. A forged image that is not a JPEG never reaches it.
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

import pytest
from monitor_cases import BROWSER, browser_fixture, live_monitor, page_fixture, put  # noqa: F401
from synthetic import synthetic_game

from chaincatch.deploy.processes import free_port
from chaincatch.monitor.frames import Frame
from chaincatch.protocol import keys
from chaincatch.protocol.messages import CameraImage, ObservedPoses, RobotPose, encode

if TYPE_CHECKING:
    from playwright.sync_api import Page

WAIT_MS = 20_000

pytestmark = [*BROWSER, pytest.mark.timeout(120), pytest.mark.integration]


def jpeg(width: int = 64, height: int = 48) -> bytes:
    image = pytest.importorskip("PIL.Image", reason="needs Pillow to make a JPEG")
    out = io.BytesIO()
    image.new("RGB", (width, height), (40, 120, 200)).save(out, format="JPEG")
    return out.getvalue()


def poses_of(step: Frame, names: list[str], game: str) -> ObservedPoses:
    """Robot 0 seen where the game says, robot 1 a cell and a half off, robot 2 unseen."""
    robots = {}
    for agent, (x, y) in enumerate(step["positions"]):
        dx = 1.5 if agent == 1 else 0.0
        robots[names[agent]] = RobotPose(agent != 2, x + 0.5 + dx, y + 0.5, 90.0, 0.9)
    return ObservedPoses(game, 7, 0.25, robots)


def test_the_page_shows_the_observed_poses_and_the_cameras_frame(page: Page) -> None:
    game = f"camera-{free_port()}"
    frames = [{**f, "game": game} for f in synthetic_game(agents=4, width=16, height=16, steps=6)]
    names = [a["name"] for a in frames[0]["agents"]]
    with live_monitor(page, frames[0]) as (camera, server, source):
        for frame in frames[1:4]:
            put(camera, frame)
        page.wait_for_function(
            "document.querySelector('#cycle').textContent === '3'", timeout=WAIT_MS
        )
        not_a_jpeg = CameraImage(game, 6, 0.2, b"<svg onload=alert(1)>")
        camera.publish(keys.camera_image(game), encode(not_a_jpeg))
        camera.publish(keys.camera_poses(game), encode(poses_of(frames[3], names, game)))
        camera.publish(keys.camera_image(game), encode(CameraImage(game, 7, 0.25, jpeg())))
        page.wait_for_selector("#camera-card", state="visible", timeout=WAIT_MS)
        page.wait_for_function(
            "document.querySelector('#camera').naturalWidth === 64", timeout=WAIT_MS
        )
        assert "frame 7" in (page.text_content("#camera-caption") or "")
        page.wait_for_function(
            "document.querySelector('#robots tr[data-agent-id=\"0\"] td.seen')"
            ".textContent !== ''",
            timeout=WAIT_MS,
        )
        seen = page.eval_on_selector_all(
            "#robots td.seen", "cells => cells.map(c => [c.textContent, c.className])"
        )
        x0, y0 = frames[3]["positions"][0]
        assert seen[0] == [f"{x0 + 0.5:.1f}, {y0 + 0.5:.1f}", "seen "]
        assert seen[1][1] == "seen stray" and seen[2] == ["not seen", "seen unseen"]
        assert server.hub.rejected_frames + source.rejected == 1  # the one not a JPEG
        assert page.locator("#robots th.seen").is_visible()
