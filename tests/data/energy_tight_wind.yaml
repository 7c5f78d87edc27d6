# bench_energy's seed 3 in 6 m/s from the north: the battery binds in wind (issue 22)
origin:
  lat_deg: -35.363262
  lon_deg: 149.165237
  alt_amsl_m: 584.0
uav:
  altitude_m: 50
  speed_m_s: 8
  profile: arducopter
planner:
  seed: 3
users:
- id: u1
  kind: ground
  enu_m:
  - -70.4
  - -20.1
  - 0.0
  data_mbit: 17.95
  endurance_s: 136.6
- id: u2
  kind: aerial
  enu_m:
  - 108.7
  - 47.5
  - 50.5
  data_mbit: 34.31
  endurance_s: 81.5
- id: u3
  kind: ground
  enu_m:
  - 72.6
  - -2.0
  - 0.0
  data_mbit: 21.46
  endurance_s: 173.8
- id: u4
  kind: aerial
  enu_m:
  - -66.5
  - -79.4
  - 56.0
  data_mbit: 27.22
  endurance_s: 178.9
- id: u5
  kind: ground
  enu_m:
  - -6.0
  - -108.3
  - 0.0
  data_mbit: 28.5
  endurance_s: 50.2
- id: u6
  kind: aerial
  enu_m:
  - -109.8
  - -70.7
  - 62.1
  data_mbit: 6.09
  endurance_s: 178.5
- id: u7
  kind: ground
  enu_m:
  - -20.1
  - -101.2
  - 0.0
  data_mbit: 35.76
  endurance_s: 154.3
battery:
  capacity_mah: 1800
  voltage_v: 12.6
  reserve_pct: 20
wind:
  speed_m_s: 6.0
  from_deg: 0.0
