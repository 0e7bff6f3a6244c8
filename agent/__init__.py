"""agent part of chaincatch."""
