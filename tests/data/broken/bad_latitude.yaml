origin: {lat_deg: -95, lon_deg: 149.165237, alt_amsl_m: 584.0}
users:
  - {id: u1, kind: ground, enu_m: [0, 0, 0], data_mbit: 1, endurance_s: 5}
