users:
  - {id: "a\nb", kind: ground, enu_m: [0, 0, 0], data_mbit: 1, endurance_s: 5}
