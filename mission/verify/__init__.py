"""Verification, one home: independent checks of plans and of flown data.

Import the submodules directly (this package re-exports nothing):

- :mod:`mission.verify.plan`: ``skyform verify``, the re-check of a plan file against its envelopes.
- :mod:`mission.verify.margins`, :mod:`mission.verify.consistency`: its envelope margins and
  kinematic consistency; :mod:`mission.verify.verdict`: its verdict and formats.
- :mod:`mission.verify.flown`: flown-data compliance (simulator states or a log's arrays).
- :mod:`mission.verify.tracks`: track metrics against a plan (formation, altitude, line of sight).
- :mod:`mission.verify.failsafe`: did the telemetry failsafe fire exactly on the log's gaps.
"""
