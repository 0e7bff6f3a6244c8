"""docs/foxglove-layout.json: a Foxglove layout for chaincatch games (foxglove-sdk's builder).

A 3D panel of the arena (`/scene`, looking down on a default 75 x 75 arena), the log of
catches (`/catches`), and plots of the chain's length and the missed moves (`/state`).
The file is generated, so that it names only channels that our recordings carry:

    python -m chaincatch.monitor.foxglove_layout > docs/foxglove-layout.json
"""

from __future__ import annotations

import json
from typing import Any

from chaincatch.protocol.foxglove_frames import SCENE_FRAME, require_foxglove

ARENA_CENTRE = (37.0, 37.0, 0.0)  # the default 75 x 75 arena; pan in Foxglove for others


def layout() -> dict[str, Any]:
    """The layout as a JSON object."""
    require_foxglove()
    import foxglove.layouts as fl

    scene = fl.ThreeDeePanel(
        title="arena",
        config=fl.ThreeDeeConfig(
            follow_tf=SCENE_FRAME,
            topics={"/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True)},
            camera_state=fl.ThreeDeeCameraState(
                perspective=False, distance=110.0, target_offset=ARENA_CENTRE
            ),
        ),
    )
    catches = fl.LogPanel(
        title="catches",
        config=fl.LogConfig(topic_to_render="/catches", show_name=True, show_level=True),
    )

    def plot(title: str, *series: tuple[str, str]) -> Any:
        return fl.PlotPanel(
            title=title,
            config=fl.PlotConfig(
                paths=[fl.PlotSeries(value=value, label=label) for value, label in series],
                show_legend=True,
            ),
        )

    chain = plot("chain", ("/state.chain_length", "chain length"), ("/state.escapees", "escapees"))
    missed = plot(
        "missed moves",
        ("/state.missed_total", "missed so far"),
        ("/state.missed", "missed this cycle"),
    )
    side = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(content=catches),
            fl.SplitItem(content=chain),
            fl.SplitItem(content=missed),
        ],
    )
    content = fl.SplitContainer(
        direction="row",
        items=[fl.SplitItem(proportion=2, content=scene), fl.SplitItem(proportion=1, content=side)],
    )
    return dict(json.loads(fl.Layout(content=content).to_json()))


def layout_json() -> str:
    return json.dumps(layout(), indent=2) + "\n"


if __name__ == "__main__":
    print(layout_json(), end="")
