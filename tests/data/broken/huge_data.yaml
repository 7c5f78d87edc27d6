users:
  - {id: u1, kind: ground, enu_m: [0, 0, 0], data_gbyte: 1.0e+306, endurance_s: 5}
