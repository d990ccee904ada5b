"""The ``circular_formation`` mission type."""
