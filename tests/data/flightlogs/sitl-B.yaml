origin:
  alt_amsl_m: 584.0
  lat_deg: -35.363262
  lon_deg: 149.165237
planner:
  algorithm: exact
  end: rtl
  seed: 1
uav:
  altitude_m: 30.0
  profile: arducopter
  speed_m_s: 7.0
users:
- data_mbit: 20
  endurance_s: 2000
  enu_m:
  - 60
  - 40
  - 0
  id: u1
  kind: ground
- data_mbit: 50
  endurance_s: 2000
  enu_m:
  - 200
  - 90
  - 0
  id: u2
  kind: ground
- data_mbit: 30
  endurance_s: 2000
  enu_m:
  - 130
  - -160
  - 0
  id: u3
  kind: ground
- data_mbit: 80
  endurance_s: 2000
  enu_m:
  - -40
  - -90
  - 0
  id: u4
  kind: ground
- data_mbit: 40
  endurance_s: 2000
  enu_m:
  - -220
  - 30
  - 0
  id: u5
  kind: ground
