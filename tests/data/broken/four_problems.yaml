# four problems, all reported in one run (item 3 of issue 11)
users:
  - {id: u1, kind: ground, enu_m: [0, 0, 0], data_mbit: -3, endurance_s: 5}
  - {id: u2, kind: ground, enu_m: [10, 0, 0], data_mbit: 1, endurance_s: 0}
  - {id: u1, kind: ground, enu_m: [20, 0, 0], data_mbit: 1, endurance_s: 5}
  - {id: d1, kind: aerial, enu_m: [30, 0, 10], data_mbit: 1, endurance_s: 5}
