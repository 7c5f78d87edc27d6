users:
  - {id: u1, kind: ground, enu_m: [0, 0, 0], data_kbit: "1e400", endurance_s: 5}
