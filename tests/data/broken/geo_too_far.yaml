origin: {lat_deg: -35.363262, lon_deg: 149.165237, alt_amsl_m: 584.0}
users:
  - {id: u1, kind: ground, geo: {lat_deg: -34.0, lon_deg: 149.165237}, data_mbit: 1, endurance_s: 5}
