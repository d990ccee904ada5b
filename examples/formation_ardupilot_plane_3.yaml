# Three ArduPilot SITL "plane" airframes (airframe ardupilot_plane: the 2 kg trainer built into
# ArduPilot's SITL, its envelope measured by flying the real autopilot, sim/measure_arduplane.py;
# our SITL flies it as the JSBSim model sim/aircraft/ardupilot_plane) in a 40 m vee, rigid
# formation at 22 m/s north, climbing 40 m on the first leg, then a 90 degree right turn.
#
#        a          slots (forward_m, right_m): a (0, 0) lead, b (-40, -40), c (-40, 40)
#     b     c
#
# The envelope's r_min (130 m) is wide for a 2 kg aircraft: the plane slips in turns (at 45 deg
# of bank it turns like a coordinated 36 deg), so its measured tightest turn at v_max is 125 m.
# The climb: the leg to the first waypoint flies to up_m 120 (+40 m), the whole formation
# together (planner/core/vertical.py: 70 % of the team's vertical limits, ~1.25 m/s).
# The links are udpin, like ArduPilot SITL's --serial0 udpclient: the bridge listens, the
# vehicle (ours, or a real arduplane started with --serial0 udpclient:127.0.0.1:PORT) sends.
name: formation_ardupilot_plane_3
origin: {lat_deg: 46.9125, lon_deg: 7.4990, alt_m: 510.0}   # Bern-Belp area, ground level
vehicles:
  - id: a
    sysid: 1
    airframe: ardupilot_plane
    initial: {north_m: 0, east_m: 0, up_m: 80, heading_deg: 0, airspeed_mps: 22}
    link: udpin:127.0.0.1:14601
  - id: b
    sysid: 2
    airframe: ardupilot_plane
    initial: {north_m: -40, east_m: -40, up_m: 80, heading_deg: 0, airspeed_mps: 22}
    link: udpin:127.0.0.1:14602
  - id: c
    sysid: 3
    airframe: ardupilot_plane
    initial: {north_m: -40, east_m: 40, up_m: 80, heading_deg: 0, airspeed_mps: 22}
    link: udpin:127.0.0.1:14603
wind: {north_mps: 0.0, east_mps: 0.0}
mission:
  type: rigid_formation
  dt_s: 0.5
  duration_max_s: 400
  cruise_mps: 22
  acceptance_radius_m: 100
  waypoints:
    - {north_m: 1200, east_m: 0, up_m: 120}   # climb 40 m on this leg
    - {north_m: 2000, east_m: 0}              # 90 degree right turn here
    - {north_m: 2000, east_m: 1500}
  offsets:
    a: {forward_m: 0, right_m: 0}
    b: {forward_m: -40, right_m: -40}
    c: {forward_m: -40, right_m: 40}
