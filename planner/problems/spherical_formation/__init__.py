"""The ``spherical_formation`` mission type."""
