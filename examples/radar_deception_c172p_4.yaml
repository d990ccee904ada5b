# Radar deception flown by four Cessna 172P (JSBSim c172p; default envelope from
# planner.core.airframes: 30-55 m/s, r_min 250 m, bank 35 deg, 0.5 m/s^2, 0.03 rad/s^2, climb 3 m/s).
#
# Phantom: a virtual aircraft at 3000 m, 160 +/- 10 m/s, r_min 1200 m (bank 70 deg lets the
# radius bind: 68 deg needed at 170 m/s), stall 70 m/s, 2 m/s^2, 0.02 rad/s^2.  The UAVs fly at
# lam * V with lam ~ 0.25-0.28, i.e. 40-45 m/s, well inside the c172p band, at 750-845 m
# (lam * 3000 m), and turn at lam * 1200 m >= 300 m > 250 m when the phantom turns hardest.
# Flight: ~140 s (phantom ~21 km at 160 m/s), short enough for a JSBSim SITL test.
#
# Geometry (local north/east/up, m; radars on the ground):
#   radars (-8000, -6000), (-6000, 12000), (14000, -9000), (22000, 20000);
#   phantom starts at (0, 0, 3000) heading north; goal (14000, 16000), r = 500 m (~49 deg right).
# Each UAV starts on its line of sight, parallel to the phantom (lam' = 0):
#   p_i = R_i + lam_i (P - R_i), lam_i = V_i / 160 with V_i = 40, 41.5, 43.5, 45 m/s
#   (lam = 0.25, 0.259375, 0.271875, 0.28125); the local goal drives lam_i to 42.5/160.
name: radar_deception_c172p_4
origin: {lat_deg: 46.9125, lon_deg: 7.4990, alt_m: 510.0}
vehicles:
  - id: a
    sysid: 1
    airframe: c172p
    initial: {north_m: -6000.0, east_m: -4500.0, up_m: 750.0, heading_deg: 0, airspeed_mps: 40}
    link: udpout:127.0.0.1:14561
  - id: b
    sysid: 2
    airframe: c172p
    initial: {north_m: -4443.75, east_m: 8887.5, up_m: 778.125, heading_deg: 0, airspeed_mps: 41.5}
    link: udpout:127.0.0.1:14562
  - id: c
    sysid: 3
    airframe: c172p
    initial: {north_m: 10193.75, east_m: -6553.125, up_m: 815.625, heading_deg: 0, airspeed_mps: 43.5}
    link: udpout:127.0.0.1:14563
  - id: d
    sysid: 4
    airframe: c172p
    initial: {north_m: 15812.5, east_m: 14375.0, up_m: 843.75, heading_deg: 0, airspeed_mps: 45}
    link: udpout:127.0.0.1:14564
mission:
  type: radar_deception
  dt_s: 0.5
  duration_max_s: 180
  phantom:
    north_m: 0
    east_m: 0
    up_m: 3000
    heading_deg: 0
    airspeed_mps: 160
    envelope: {v_stall_mps: 70, v_min_mps: 150, v_max_mps: 170, bank_max_deg: 70, r_min_m: 1200,
               accel_max_mps2: 2, turn_accel_max_rps2: 0.02}
  goal: {north_m: 14000, east_m: 16000, radius_m: 500}
  radars:                          # one per vehicle, in the vehicles' order
    - {north_m: -8000, east_m: -6000, up_m: 0}
    - {north_m: -6000, east_m: 12000, up_m: 0}
    - {north_m: 14000, east_m: -9000, up_m: 0}
    - {north_m: 22000, east_m: 20000, up_m: 0}
