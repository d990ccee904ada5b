# The spherical formation of examples/spherical_4.yaml flown by four Cessna 172P (JSBSim c172p)
# in wind. Sphere radius 1200 m about a centre 1200 m up; polar angles 24, 12, 0, -12 deg (orbit
# radii 1096, 1174, 1200, 1174 m at 1688, 1449, 1200, 951 m up: the c172p's 30-55 m/s band
# cannot fly the seed's 2:1 radii at one angular rate, so the latitudes are compressed). The
# line formation (every phase 36 deg from the leader), the leader at 2.1 deg/s (ground speeds
# 40-44 m/s), the directed graph with 0-1 s time-varying delays are those of spherical_4.
#
# Wind: 3 m/s towards the east, a 1.5 m/s north gust with a 60 s period and an altitude shear of
# 0.001 (m/s)/m in the east component about 1200 m. The formation is defined over the ground; the
# vehicles plan in airspeed (air velocity = ground velocity - wind), so the airspeed and the air
# turn rate vary around each orbit; every sample stays inside the envelope, downwind included.
name: spherical_c172p_4_wind
origin: {lat_deg: 46.9125, lon_deg: 7.4990, alt_m: 510.0}
vehicles:
  - id: c1
    sysid: 1
    airframe: c172p
    initial: {north_m: 1085.3, east_m: 154.5, up_m: 1650, heading_deg: 98.75, airspeed_mps: 37.21}
    link: udpout:127.0.0.1:14561
  - id: c2
    sysid: 2
    airframe: c172p
    initial: {north_m: 891.2, east_m: 763.9, up_m: 1500, heading_deg: 133.34, airspeed_mps: 40.79}
    link: udpout:127.0.0.1:14562
  - id: c3
    sysid: 3
    airframe: c172p
    initial: {north_m: 911.1, east_m: 780.9, up_m: 1100, heading_deg: 133.28, airspeed_mps: 41.75}
    link: udpout:127.0.0.1:14563
  - id: c4
    sysid: 4
    airframe: c172p
    initial: {north_m: 1162.1, east_m: 165.4, up_m: 900, heading_deg: 98.70, airspeed_mps: 40.05}
    link: udpout:127.0.0.1:14564
wind:
  north_mps: 0.0
  east_mps: 3.0
  variation:
    - {north_mps: 1.5, east_mps: 0.0, period_s: 60.0, phase_deg: 0.0}
  gradient: {north_per_s: 0.0, east_per_s: 0.001, ref_up_m: 1200.0}
mission:
  type: spherical_formation
  dt_s: 0.1
  duration_max_s: 420
  min_separation_m: 100
  sphere: {north_m: 0.0, east_m: 0.0, up_m: 1200.0, radius_m: 1200.0}
  leader: {phase_deg: 0.0, rate_dps: 2.1}
  orbits:
    c1: {polar_deg: 24.0, phase_deg: 36.0}
    c2: {polar_deg: 12.0, phase_deg: 36.0}
    c3: {polar_deg: 0.0, phase_deg: 36.0}
    c4: {polar_deg: -12.0, phase_deg: 36.0}
  communication:
    edges: [[leader, c1], [c1, c2], [c2, c3], [c3, c4], [c4, c1]]
    delay: {min_s: 0.0, max_s: 1.0, period_s: 7.0, seed: 1}
  controller: delay_aware
