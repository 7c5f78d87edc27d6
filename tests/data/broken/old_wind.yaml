flight: {wind_enu_m_s: [-6, 0, 0]}
users:
  - {id: u1, kind: ground, enu_m: [0, 0, 0], data_mbit: 1, endurance_s: 5}
