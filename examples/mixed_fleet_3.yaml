# A heterogeneous formation: one Piper J3 Cub (JSBSim J3Cub) leading two Skywalker X8 flying
# wings (skyform's small-UAV model, sim/aircraft/skywalker_x8) in a 40 m vee, rigid formation at
# 22 m/s, north then a 90 degree right turn.
#
# The team's speed band is the intersection of the members' straight-flight bands
# (planner/core/fleet.py): J3Cub [20, 30] m/s and skywalker_x8 [12, 24] m/s give [20, 24] m/s. In the
# turn the outer X8 flies faster (V + 40 m * U) and the inner one slower, so the formation's turn
# rate is limited by the outer X8's v_max of 24 m/s (planner/core/virtual_structure.py,
# formation_turn_rate_limit), not by either airframe's own turn rate.
#
# Why no Cessna 172P: the c172p must fly at >= 1.2 * 24.0 = 28.8 m/s (stall margin) while the
# X8 model cannot fly level there: its thrust is F = 0.5 rho S_prop Vd (Vd - V) with
# Vd = V + throttle (30 - V), i.e. at most 2.2 N at 28.8 m/s, and its parasitic drag alone
# (CD0 0.0197, S 0.75 m^2) is 7.5 N. A c172p, J3Cub and X8 team therefore shares no speed and
# is rejected: see rejected/mixed_fleet_3_no_common_speed.yaml. (A c172p with a J3Cub alone
# would share only [28.8, 30] m/s, with overrides at the edge of both models' trim: no room to
# turn a formation.)
name: mixed_fleet_3
origin: {lat_deg: 46.9125, lon_deg: 7.4990, alt_m: 510.0}
vehicles:
  - id: cub
    sysid: 1
    airframe: J3Cub
    initial: {north_m: 0, east_m: 0, up_m: 200, heading_deg: 0, airspeed_mps: 22}
    link: udpout:127.0.0.1:14581
  - id: x8l
    sysid: 2
    airframe: skywalker_x8
    initial: {north_m: -40, east_m: -40, up_m: 200, heading_deg: 0, airspeed_mps: 22}
    link: udpout:127.0.0.1:14582
  - id: x8r
    sysid: 3
    airframe: skywalker_x8
    initial: {north_m: -40, east_m: 40, up_m: 200, heading_deg: 0, airspeed_mps: 22}
    link: udpout:127.0.0.1:14583
mission:
  type: rigid_formation
  dt_s: 0.5
  duration_max_s: 400
  cruise_mps: 22
  acceptance_radius_m: 100
  waypoints:
    - {north_m: 1200, east_m: 0}
    - {north_m: 2000, east_m: 0}      # 90 degree right turn here
    - {north_m: 2000, east_m: 3000}
  offsets:
    cub: {forward_m: 0, right_m: 0}
    x8l: {forward_m: -40, right_m: -40}
    x8r: {forward_m: -40, right_m: 40}
