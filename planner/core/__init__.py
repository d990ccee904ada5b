"""Shared kinematics and types every problem uses: envelopes, frames, specs, plans, wind,
airframes, loiter."""
