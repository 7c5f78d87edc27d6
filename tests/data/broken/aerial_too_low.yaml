users:
  - {id: drone, kind: aerial, enu_m: [0, 0, 20], data_mbit: 1, endurance_s: 5}
