"""docs/foxglove-layout.json: a Foxglove layout for chaincatch games (foxglove-sdk's builder).

A 3D panel of the arena (`/scene`, looking down on a default 75 x 75 arena), the log of
catches (`/catches`), and plots of the chain's length and the missed moves (`/state`).
The file is generated, so that it names only channels that our recordings carry:

    python -m chaincatch.monitor.foxglove_layout > docs/foxglove-layout.json
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from chaincatch.protocol.foxglove_frames import SCENE_FRAME, require_foxglove

if TYPE_CHECKING:  # foxglove-sdk is an extra: imported when a layout is made
    import foxglove.layouts as fl

ARENA_CENTRE = (37.0, 37.0, 0.0)  # the default 75 x 75 arena; pan in Foxglove for others


def layout() -> dict[str, Any]:
    """The layout as a JSON object: the arena, and beside it the catches and the plots."""
    require_foxglove()
    import foxglove.layouts as fl

    content = fl.SplitContainer(
        direction="row",
        items=[
            fl.SplitItem(proportion=2, content=arena_panel()),
            fl.SplitItem(proportion=1, content=side_column()),
        ],
    )
    return dict(json.loads(fl.Layout(content=content).to_json()))


def arena_panel() -> fl.ThreeDeePanel:
    """The 3D panel of `/scene`, looking straight down on the arena."""
    import foxglove.layouts as fl

    return fl.ThreeDeePanel(
        title="arena",
        config=fl.ThreeDeeConfig(
            follow_tf=SCENE_FRAME,
            topics={"/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True)},
            camera_state=fl.ThreeDeeCameraState(
                perspective=False, distance=110.0, target_offset=ARENA_CENTRE
            ),
        ),
    )


def side_column() -> fl.SplitContainer:
    """The log of catches above the plots of the chain and of the missed moves."""
    import foxglove.layouts as fl

    catches = fl.LogPanel(
        title="catches",
        config=fl.LogConfig(topic_to_render="/catches", show_name=True, show_level=True),
    )
    chain = plot("chain", ("/state.chain_length", "chain length"), ("/state.escapees", "escapees"))
    missed = plot(
        "missed moves",
        ("/state.missed_total", "missed so far"),
        ("/state.missed", "missed this cycle"),
    )
    return fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(content=catches),
            fl.SplitItem(content=chain),
            fl.SplitItem(content=missed),
        ],
    )


def plot(title: str, *series: tuple[str, str]) -> fl.PlotPanel:
    """A plot of `series`, each a (field path, label) of a recording's channel."""
    import foxglove.layouts as fl

    return fl.PlotPanel(
        title=title,
        config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=value, label=label) for value, label in series],
            show_legend=True,
        ),
    )


def layout_json() -> str:
    return json.dumps(layout(), indent=2) + "\n"


if __name__ == "__main__":
    print(layout_json(), end="")
