# a reserve of 100 % leaves nothing to fly with
battery: {capacity_wh: 60, voltage_v: 12.6, reserve_pct: 100}
users:
  - {id: u1, kind: ground, enu_m: [50, 0, 0], data_mbit: 10, endurance_s: 100}
