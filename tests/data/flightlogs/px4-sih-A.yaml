# A small mission for the vendored PX4 SIH ULog px4-sih-A.ulg (make_px4_ulogs.py):
# three users near PX4 SIH's default home, served at 30 m with the px4 profile.
origin: {lat_deg: 45.467116, lon_deg: -73.757837, alt_amsl_m: 32.34}
uav: {altitude_m: 30, speed_m_s: 8, profile: px4}
planner: {seed: 1}
users:
  - {id: north, kind: ground, enu_m: [10.0, 60.0, 0.0], data_mbit: 20, endurance_s: 120}
  - {id: east, kind: ground, enu_m: [55.0, 20.0, 0.0], data_mbit: 30, endurance_s: 120}
  - {id: drone, kind: aerial, enu_m: [30.0, -35.0, 55.0], data_mbit: 15, endurance_s: 120}
