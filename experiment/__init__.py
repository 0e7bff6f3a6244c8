"""experiment part of chaincatch."""
