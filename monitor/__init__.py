"""monitor part of chaincatch."""
