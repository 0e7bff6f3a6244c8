"""coordinator part of chaincatch."""
