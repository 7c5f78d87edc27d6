# in range and within the ground tolerance, but at the service altitude: d = 0
uav: {altitude_m: 5}
service: {ground_alt_tolerance_m: 5}
users:
  - {id: g, kind: ground, enu_m: [0, 0, 5], data_mbit: 1, endurance_s: 5}
