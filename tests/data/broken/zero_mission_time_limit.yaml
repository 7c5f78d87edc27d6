# the mission time limit (not planner.time_limit_s, the compute time) must be positive
planner: {mission_time_limit_s: 0}
users:
  - {id: u1, kind: ground, enu_m: [0, 0, 0], data_mbit: 1, endurance_s: 50}
