users:
  - {id: u1, kind: ground, enu_m: [0, 0, 0], data_mbit: yes, endurance_s: 5}
