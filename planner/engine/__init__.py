"""The problem contract, the distributed and centralised engines, the mission-type registry."""
