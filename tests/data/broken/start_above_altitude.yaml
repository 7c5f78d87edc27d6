uav: {start_enu_m: [0, 0, 120], altitude_m: 100}
users:
  - {id: u1, kind: ground, enu_m: [0, 0, 0], data_mbit: 1, endurance_s: 5}
