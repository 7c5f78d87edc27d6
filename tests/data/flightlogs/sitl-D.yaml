origin:
  alt_amsl_m: 584.0
  lat_deg: -35.363262
  lon_deg: 149.165237
planner:
  algorithm: exact
  end: rtl
  seed: 1
uav:
  altitude_m: 60.0
  profile: arducopter
  speed_m_s: 9.0
users:
- data_mbit: 30
  endurance_s: 2000
  enu_m:
  - 250
  - 0
  - 0
  id: u1
  kind: ground
- data_mbit: 20
  endurance_s: 2000
  enu_m:
  - 260
  - 180
  - 0
  id: u2
  kind: ground
- data_mbit: 60
  endurance_s: 2000
  enu_m:
  - 40
  - 260
  - 0
  id: u3
  kind: ground
- data_mbit: 30
  endurance_s: 2000
  enu_m:
  - -180
  - 120
  - 0
  id: u4
  kind: ground
- data_mbit: 50
  endurance_s: 2000
  enu_m:
  - -120
  - -200
  - 0
  id: u5
  kind: ground
- data_mbit: 20
  endurance_s: 2000
  enu_m:
  - 100
  - -120
  - 0
  id: u6
  kind: ground
