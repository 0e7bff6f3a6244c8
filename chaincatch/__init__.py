"""Chain Catch: the game, its strategies and its robots."""

__version__ = "0.1.0"
