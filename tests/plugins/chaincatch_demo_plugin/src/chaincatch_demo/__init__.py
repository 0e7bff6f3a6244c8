"""A Chain Catch strategy plugin package (the tests install it into a temporary venv)."""
