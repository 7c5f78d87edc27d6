# the exact solver packs (set, last) in 29 bits: at most 24 users
planner: {exact_max_users: 25}
users:
  - {id: u1, kind: ground, enu_m: [0, 0, 0], data_mbit: 1, endurance_s: 5}
