origin:
  lat_deg: -35.363262
  lon_deg: 149.165237
  alt_amsl_m: 584.0
uav:
  altitude_m: 50
  speed_m_s: 6
  profile: arducopter
planner:
  margin_s: 0
  margin_percent: 0
  seed: 1
users:
- id: u1
  kind: ground
  enu_m:
  - 80
  - 20
  - 0.0
  data_mbit: 15.0
  endurance_s: 47.07
- id: u2
  kind: ground
  enu_m:
  - 40
  - -80
  - 0.0
  data_mbit: 15.0
  endurance_s: 72.08
- id: u3
  kind: ground
  enu_m:
  - -50
  - -70
  - 0.0
  data_mbit: 15.0
  endurance_s: 93.73
- id: u4
  kind: ground
  enu_m:
  - -90
  - 10
  - 0.0
  data_mbit: 15.0
  endurance_s: 115.33
- id: u5
  kind: ground
  enu_m:
  - -20
  - 80
  - 0.0
  data_mbit: 15.0
  endurance_s: 138.78
