# Seed 001 (Ai, Zhang, Chen), Section 4, scaled to a small fixed-wing UAV (the Skywalker X8
# model, 12-24 m/s, r_min 40 m; the seed's UAVs fly 12-15 m/s): four vehicles on circles of
# one sphere (radius 8 -> 300 m, centre 400 m up) in the seed's line formation (every phase
# psi*_i = pi/5 = 36 deg from the virtual leader), with the seed's directed leader-rooted graph
# idea and time-varying delays of 0-1 s on every vehicle-to-vehicle edge.
#
# Polar angles: the seed's pi/3, pi/6, 0, -pi/6 scaled by 5/6 to 50, 25, 0, -25 deg (orbit
# radii 193, 272, 300, 272 m at 630, 527, 400, 273 m up): at one angular rate the speeds go as
# the radii, and the seed's 2:1 radii need more than the X8's (or any bundled airframe's) 2:1
# speed band. The leader turns at 4.1 deg/s: ground speeds 13.8-21.5 m/s. The vehicles start
# on their orbit circles near the seed's initial azimuths (8.1 and 40.6 deg), 20-70 m off the
# sphere in altitude, flying the tangent; v2 and v4 share the 272 m cylinder and stay > 200 m
# apart vertically. Plan with `skyform plan examples/spherical_4.yaml -o plan.json --plot p.png`.
name: spherical_4
origin: {lat_deg: 46.9125, lon_deg: 7.4990, alt_m: 510.0}
vehicles:
  - id: v1
    sysid: 1
    airframe: skywalker_x8
    initial: {north_m: 190.9, east_m: 27.2, up_m: 680, heading_deg: 98.10, airspeed_mps: 13.80}
    link: udpout:127.0.0.1:14561
  - id: v2
    sysid: 2
    airframe: skywalker_x8
    initial: {north_m: 206.4, east_m: 176.9, up_m: 480, heading_deg: 130.60, airspeed_mps: 19.46}
    link: udpout:127.0.0.1:14562
  - id: v3
    sysid: 3
    airframe: skywalker_x8
    initial: {north_m: 227.8, east_m: 195.2, up_m: 330, heading_deg: 130.60, airspeed_mps: 21.47}
    link: udpout:127.0.0.1:14563
  - id: v4
    sysid: 4
    airframe: skywalker_x8
    initial: {north_m: 269.2, east_m: 38.3, up_m: 250, heading_deg: 98.10, airspeed_mps: 19.46}
    link: udpout:127.0.0.1:14564
mission:
  type: spherical_formation
  dt_s: 0.1
  duration_max_s: 420
  min_separation_m: 50
  sphere: {north_m: 0.0, east_m: 0.0, up_m: 400.0, radius_m: 300.0}
  leader: {phase_deg: 0.0, rate_dps: 4.1}
  orbits:
    v1: {polar_deg: 50.0, phase_deg: 36.0}
    v2: {polar_deg: 25.0, phase_deg: 36.0}
    v3: {polar_deg: 0.0, phase_deg: 36.0}
    v4: {polar_deg: -25.0, phase_deg: 36.0}
  communication:
    # [from, to]: "to" hears "from"; leader -> v1 -> v2 -> v3 -> v4 -> v1 (a directed cycle)
    edges: [[leader, v1], [v1, v2], [v2, v3], [v3, v4], [v4, v1]]
    delay: {min_s: 0.0, max_s: 1.0, period_s: 7.0, seed: 1}
  controller: delay_aware
