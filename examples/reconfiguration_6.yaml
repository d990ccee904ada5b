# Seed 000, chapter VII (Fig. 23-24): six mobile agents change formation shape on the way
# through waypoints: two rows of three (1 m spacing: the seed's 0.5 m
# and the whole geometry doubled, 1 m being skyform's smallest slot spacing), then a line abreast once waypoint 0 is
# reached, then a single column after waypoint 1. Same agent limits as examples/formation_6.yaml.
# The planner keeps every vehicle at least half the smallest slot spacing (0.5 m) from every
# other during the changes, sequencing a change through an intermediate shape when needed.
name: reconfiguration_6
origin: {lat_deg: 30.6187, lon_deg: -96.3365, alt_m: 100.0}   # College Station (seed 000's campus)
vehicles:
  - id: a
    sysid: 1
    airframe: custom
    envelope: {v_stall_mps: 0, v_min_mps: 0.2, v_max_mps: 1.0, bank_max_deg: 80, r_min_m: 0.4, accel_max_mps2: 0.5, turn_accel_max_rps2: 6.0}
    initial: {north_m: 0, east_m: -1, up_m: 0, heading_deg: 0, airspeed_mps: 0.6}
    link: udpout:127.0.0.1:14571
  - id: b
    sysid: 2
    airframe: custom
    envelope: {v_stall_mps: 0, v_min_mps: 0.2, v_max_mps: 1.0, bank_max_deg: 80, r_min_m: 0.4, accel_max_mps2: 0.5, turn_accel_max_rps2: 6.0}
    initial: {north_m: 0, east_m: 0, up_m: 0, heading_deg: 0, airspeed_mps: 0.6}
    link: udpout:127.0.0.1:14572
  - id: c
    sysid: 3
    airframe: custom
    envelope: {v_stall_mps: 0, v_min_mps: 0.2, v_max_mps: 1.0, bank_max_deg: 80, r_min_m: 0.4, accel_max_mps2: 0.5, turn_accel_max_rps2: 6.0}
    initial: {north_m: 0, east_m: 1, up_m: 0, heading_deg: 0, airspeed_mps: 0.6}
    link: udpout:127.0.0.1:14573
  - id: d
    sysid: 4
    airframe: custom
    envelope: {v_stall_mps: 0, v_min_mps: 0.2, v_max_mps: 1.0, bank_max_deg: 80, r_min_m: 0.4, accel_max_mps2: 0.5, turn_accel_max_rps2: 6.0}
    initial: {north_m: -1, east_m: -1, up_m: 0, heading_deg: 0, airspeed_mps: 0.6}
    link: udpout:127.0.0.1:14574
  - id: e
    sysid: 5
    airframe: custom
    envelope: {v_stall_mps: 0, v_min_mps: 0.2, v_max_mps: 1.0, bank_max_deg: 80, r_min_m: 0.4, accel_max_mps2: 0.5, turn_accel_max_rps2: 6.0}
    initial: {north_m: -1, east_m: 0, up_m: 0, heading_deg: 0, airspeed_mps: 0.6}
    link: udpout:127.0.0.1:14575
  - id: f
    sysid: 6
    airframe: custom
    envelope: {v_stall_mps: 0, v_min_mps: 0.2, v_max_mps: 1.0, bank_max_deg: 80, r_min_m: 0.4, accel_max_mps2: 0.5, turn_accel_max_rps2: 6.0}
    initial: {north_m: -1, east_m: 1, up_m: 0, heading_deg: 0, airspeed_mps: 0.6}
    link: udpout:127.0.0.1:14576
mission:
  type: reconfiguration
  dt_s: 0.1
  duration_max_s: 200
  cruise_mps: 0.6
  acceptance_radius_m: 1
  waypoints:
    - {north_m: 10, east_m: 0}
    - {north_m: 24, east_m: 6}
    - {north_m: 36, east_m: -4}
    - {north_m: 48, east_m: 4}
  shapes:
    - from_waypoint: 0
      offsets:
        a: {forward_m: 0, right_m: -1}
        b: {forward_m: 0, right_m: 0}
        c: {forward_m: 0, right_m: 1}
        d: {forward_m: -1, right_m: -1}
        e: {forward_m: -1, right_m: 0}
        f: {forward_m: -1, right_m: 1}
    - from_waypoint: 1
      offsets:
        a: {forward_m: 0, right_m: -2.5}
        b: {forward_m: 0, right_m: -1.5}
        c: {forward_m: 0, right_m: -0.5}
        d: {forward_m: 0, right_m: 0.5}
        e: {forward_m: 0, right_m: 1.5}
        f: {forward_m: 0, right_m: 2.5}
    - from_waypoint: 2
      offsets:
        a: {forward_m: -0, right_m: 0}
        b: {forward_m: -1, right_m: 0}
        c: {forward_m: -2, right_m: 0}
        d: {forward_m: -3, right_m: 0}
        e: {forward_m: -4, right_m: 0}
        f: {forward_m: -5, right_m: 0}
