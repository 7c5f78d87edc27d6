origin: {lat_deg: -35.363262, lon_deg: 149.165237, alt_amsl_m: 584.0}
uav: {altitude_m: 100, speed_m_s: 50}
planner: {seed: 3}
wind: {speed_m_s: 3, from_deg: 270, turbulence_m_s: 1}
flight: {turbulence: light}
users:
  - {id: g1, kind: ground, enu_m: [100, 0, 0], data_mbit: 20, endurance_s: 50}
  - {id: g2, kind: ground, enu_m: [0, 150, 0], data_kbit: 30000, endurance_s: 50}
  - {id: a1, kind: aerial, enu_m: [-80, -60, 120], data_mbyte: 2, endurance_s: 50}
  - {id: a2, kind: aerial, geo: {lat_deg: -35.3641, lon_deg: 149.1661, alt_m: 70}, data_mbit: 10, endurance_s: 40}
