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
  - 60
  - 40
  - 0.0
  data_mbit: 15.0
  endurance_s: 59.54
- id: u2
  kind: ground
  enu_m:
  - 120
  - -30
  - 0.0
  data_mbit: 15.0
  endurance_s: 81.44
- id: u3
  kind: ground
  enu_m:
  - 60
  - -100
  - 0.0
  data_mbit: 15.0
  endurance_s: 103.83
- id: u4
  kind: ground
  enu_m:
  - -20
  - -60
  - 0.0
  data_mbit: 15.0
  endurance_s: 125.48
- id: u5
  kind: ground
  enu_m:
  - 10
  - 60
  - 0.0
  data_mbit: 15.0
  endurance_s: 43.54
