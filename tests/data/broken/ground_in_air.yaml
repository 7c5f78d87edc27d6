users:
  - {id: walker, kind: ground, enu_m: [0, 0, 12], data_mbit: 1, endurance_s: 5}
