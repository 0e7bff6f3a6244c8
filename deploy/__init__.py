"""deploy part of chaincatch."""
