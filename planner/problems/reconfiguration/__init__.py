"""The ``reconfiguration`` mission type."""
