users:
  - {id: u1, kind: ground, geo: {lat_deg: -35.36, lon_deg: 149.16}, data_mbit: 1, endurance_s: 5}
