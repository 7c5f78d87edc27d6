# no service before a negative time: a typo
users:
  - {id: u1, kind: ground, enu_m: [0, 0, 0], data_mbit: 1, endurance_s: 50,
     available_from_s: -5}
