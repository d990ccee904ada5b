"""The ``radar_deception`` mission type."""
