"""The ``rigid_formation`` mission type."""
