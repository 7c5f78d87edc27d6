origin:
  alt_amsl_m: 584.0
  lat_deg: -35.363262
  lon_deg: 149.165237
planner:
  algorithm: exact
  end: rtl
  seed: 1
uav:
  altitude_m: 20.0
  profile: arducopter
  speed_m_s: 8.0
users:
- data_mbit: 500
  endurance_s: 2000
  enu_m: [120, 0, 0]
  id: u1
  kind: ground
