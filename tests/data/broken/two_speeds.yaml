uav: {speed_m_s: 10, max_speed_m_s: 12}
users:
  - {id: u1, kind: ground, enu_m: [0, 0, 0], data_mbit: 1, endurance_s: 5}
