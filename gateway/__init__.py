"""gateway part of chaincatch."""
