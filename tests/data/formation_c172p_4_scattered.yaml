# Four Cessna 172P scattered over ~4 km, each on its own heading, speed and altitude: the rigid
# formation of examples/formation_c172p_4.yaml (50 m diamond) has to assemble first (issue 14).
# No `assembly:` block: the vehicles are not in their slots, so the planner assembles as soon as
# possible, one run-in ahead of their centroid, heading for the first waypoint.
# Kept here, not in examples/: every example needs a recorded digest
# (tests/mission/test_example_digests.py) and this slice adds none.
# `skyform validate` says what it will do; `skyform plan` then `skyform verify` the plan.
name: formation_c172p_4_scattered
origin: {lat_deg: 46.9125, lon_deg: 7.4990, alt_m: 510.0}
vehicles:
  - id: a
    sysid: 1
    airframe: c172p
    initial: {north_m: -1500, east_m: 800, up_m: 320, heading_deg: 200, airspeed_mps: 35}
    link: udpout:127.0.0.1:14561
  - id: b
    sysid: 2
    airframe: c172p
    initial: {north_m: 600, east_m: -1200, up_m: 280, heading_deg: 45, airspeed_mps: 45}
    link: udpout:127.0.0.1:14562
  - id: c
    sysid: 3
    airframe: c172p
    initial: {north_m: 1800, east_m: 1500, up_m: 300, heading_deg: 300, airspeed_mps: 40}
    link: udpout:127.0.0.1:14563
  - id: d
    sysid: 4
    airframe: c172p
    initial: {north_m: -300, east_m: -2500, up_m: 350, heading_deg: 90, airspeed_mps: 50}
    link: udpout:127.0.0.1:14564
mission:
  type: rigid_formation
  dt_s: 0.5
  duration_max_s: 120
  cruise_mps: 40
  acceptance_radius_m: 150
  waypoints:
    - {north_m: 6000, east_m: 0}
  offsets:
    a: {forward_m: 0, right_m: 0}
    b: {forward_m: -50, right_m: -50}
    c: {forward_m: -50, right_m: 50}
    d: {forward_m: -100, right_m: 0}
