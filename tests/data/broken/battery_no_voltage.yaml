battery: {capacity_mah: 5000}
users:
  - {id: u1, kind: ground, enu_m: [50, 0, 0], data_mbit: 10, endurance_s: 100}
