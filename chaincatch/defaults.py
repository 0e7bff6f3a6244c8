"""The defaults every process agrees on: the game id and the endpoint of the game's network.

The coordinator and the router listen on `DEFAULT_ENDPOINT` unless told otherwise; the
agents, the gateway and the monitor connect to it. A game, a trace or a frame that names no
game is `DEFAULT_GAME`.
"""

from __future__ import annotations

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_GAME = "default"
