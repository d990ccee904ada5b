"""The ``constraint_corridor`` mission type."""
