"""protocol part of chaincatch."""
