origin:
  alt_amsl_m: 584.0
  lat_deg: -35.363262
  lon_deg: 149.165237
planner:
  algorithm: exact
  end: rtl
  seed: 1
uav:
  altitude_m: 80.0
  profile: arducopter
  speed_m_s: 5.0
users:
- data_mbit: 20
  endurance_s: 2000
  enu_m:
  - -90
  - 110
  - 0
  id: u1
  kind: ground
- data_mbit: 60
  endurance_s: 2000
  enu_m:
  - -30
  - 230
  - 0
  id: u2
  kind: ground
- data_mbit: 30
  endurance_s: 2000
  enu_m:
  - 150
  - 140
  - 0
  id: u3
  kind: ground
- data_mbit: 40
  endurance_s: 2000
  enu_m:
  - 80
  - -40
  - 0
  id: u4
  kind: ground
