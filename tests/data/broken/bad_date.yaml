users:
  - {id: u1, kind: ground, enu_m: [0, 0, 0], data_mbit: 1, endurance_s: 2024-13-45}
