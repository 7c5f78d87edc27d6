# paper example (U=20, seed=1): disc r = 200 m, half aerial, Table I, T_i = 50 s
origin: {lat_deg: -35.363262, lon_deg: 149.165237, alt_amsl_m: 584.0}
uav:
  start_enu_m: [0.0, 0.0, 0.0]
  altitude_m: 100.0
  speed_m_s: 50.0
  profile: paper
radio: {tx_power_w: 5.0, bandwidth_hz: 1000000.0, noise_dbm: -74.0, carrier_hz: 35000000000.0,
  path_loss_exponent: 2.0, eta_nlos: 0.3, eta_los_db: 2.0, env_x: 11.95, env_y: 0.136,
  elevation_unit: deg}
service: {aerial_min_separation_m: 20.0, aerial_min_alt_m: 50.0, ground_alt_tolerance_m: 0.0}
planner: {algorithm: double-q, timing: paper, seed: 1, alpha: 0.5, gamma: 0.8, epsilon: 0.5,
  exact_max_users: 20, end: rtl}
users:
- id: a01
  kind: aerial
  enu_m: [-172.726, -17.498, 118.329]
  data_mbit: 11.774
  endurance_s: 50.0
- id: g02
  kind: ground
  enu_m: [109.524, 97.622, 0.0]
  data_mbit: 26.7
  endurance_s: 50.0
- id: a03
  kind: aerial
  enu_m: [-81.974, -80.433, 69.162]
  data_mbit: 45.262
  endurance_s: 50.0
- id: g04
  kind: ground
  enu_m: [29.634, -175.097, 0.0]
  data_mbit: 24.022
  endurance_s: 50.0
- id: a05
  kind: aerial
  enu_m: [-83.514, -71.786, 69.132]
  data_mbit: 31.528
  endurance_s: 50.0
- id: a06
  kind: aerial
  enu_m: [116.906, -66.879, 58.155]
  data_mbit: 6.102
  endurance_s: 50.0
- id: a07
  kind: aerial
  enu_m: [70.969, 18.028, 135.523]
  data_mbit: 35.306
  endurance_s: 50.0
- id: g08
  kind: ground
  enu_m: [-124.939, -22.688, 0.0]
  data_mbit: 46.359
  endurance_s: 50.0
- id: g09
  kind: ground
  enu_m: [-87.283, 22.799, 0.0]
  data_mbit: 42.207
  endurance_s: 50.0
- id: a10
  kind: aerial
  enu_m: [94.673, 39.11, 97.191]
  data_mbit: 44.848
  endurance_s: 50.0
- id: g11
  kind: ground
  enu_m: [-109.314, -134.406, 0.0]
  data_mbit: 34.716
  endurance_s: 50.0
- id: g12
  kind: ground
  enu_m: [63.66, -84.639, 0.0]
  data_mbit: 16.05
  endurance_s: 50.0
- id: g13
  kind: ground
  enu_m: [-116.225, -76.807, 0.0]
  data_mbit: 39.583
  endurance_s: 50.0
- id: a14
  kind: aerial
  enu_m: [-12.558, 197.666, 121.991]
  data_mbit: 14.525
  endurance_s: 50.0
- id: g15
  kind: ground
  enu_m: [104.967, -165.675, 0.0]
  data_mbit: 42.407
  endurance_s: 50.0
- id: g16
  kind: ground
  enu_m: [-169.966, -10.153, 0.0]
  data_mbit: 7.822
  endurance_s: 50.0
- id: a17
  kind: aerial
  enu_m: [-146.792, -10.059, 71.522]
  data_mbit: 42.147
  endurance_s: 50.0
- id: a18
  kind: aerial
  enu_m: [2.004, -105.222, 113.933]
  data_mbit: 12.403
  endurance_s: 50.0
- id: g19
  kind: ground
  enu_m: [47.961, 64.232, 0.0]
  data_mbit: 21.882
  endurance_s: 50.0
- id: a20
  kind: aerial
  enu_m: [83.447, -178.42, 146.367]
  data_mbit: 19.253
  endurance_s: 50.0
