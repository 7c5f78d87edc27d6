# A small mission for the vendored PX4 SIH ULog px4-sih-B.ulg (make_px4_ulogs.py):
# two users at PX4's own cruise speed (MPC_XY_CRUISE 5 m/s), served at 40 m.
origin: {lat_deg: 45.467116, lon_deg: -73.757837, alt_amsl_m: 32.34}
uav: {altitude_m: 40, speed_m_s: 5, profile: px4}
planner: {seed: 2}
users:
  - {id: west, kind: ground, enu_m: [-45.0, 10.0, 0.0], data_mbit: 25, endurance_s: 150}
  - {id: south, kind: aerial, enu_m: [-10.0, -40.0, 60.0], data_mbit: 20, endurance_s: 150}
