# a battery gives its capacity once: in mAh or in Wh, not both
battery: {capacity_mah: 5000, capacity_wh: 55.5, voltage_v: 11.1}
users:
  - {id: u1, kind: ground, enu_m: [50, 0, 0], data_mbit: 10, endurance_s: 100}
