"""The ``leader_follower`` mission type."""
