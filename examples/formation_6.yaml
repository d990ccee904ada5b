# Seed 000, chapter VI (Fig. 21-22): six mobile agents keep a rigid formation (two rows of
# three; the seed's 0.5 m spacing doubled to 1 m, skyform's smallest slot spacing, and the
# whole geometry with it) through waypoints of a scouting run. Agent limits as in the seed: speed
# 0.2-1.0 m/s and minimum turn radius 0.4 m (|omega| <= (omega_max / v_max) v); the seed gives
# no acceleration limits, so accel 0.5 m/s^2 and turn-rate change 6 rad/s^2 are our choice. Ground
# robots do not stall (v_stall 0) and do not bank (bank_max_deg 80 is never the active limit).
#
#   a b c        slots (forward_m, right_m) about the reference point b; the formation heads
#   d e f        north at 0.6 m/s at t = 0
name: formation_6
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
  type: rigid_formation
  dt_s: 0.1
  duration_max_s: 200
  cruise_mps: 0.6
  acceptance_radius_m: 1
  waypoints:
    - {north_m: 12, east_m: 0}
    - {north_m: 20, east_m: 10}
    - {north_m: 16, east_m: 22}
    - {north_m: 28, east_m: 30}
  offsets:
    a: {forward_m: 0, right_m: -1}
    b: {forward_m: 0, right_m: 0}
    c: {forward_m: 0, right_m: 1}
    d: {forward_m: -1, right_m: -1}
    e: {forward_m: -1, right_m: 0}
    f: {forward_m: -1, right_m: 1}
