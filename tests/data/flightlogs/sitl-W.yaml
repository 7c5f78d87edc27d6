# An example users.yaml: a UAV base station over the Canberra model-aircraft field (the
# ArduPilot SITL home), serving four ground users and four aerial users (drones).
# Every key is documented in `plan-mission --schema`; omitted keys take the defaults of
# the paper's Table I.

# The geodetic home. ENU positions below are metres east/north/up from here, and the
# mission file's coordinates are computed from it (WGS-84, via pymap3d).
origin: {lat_deg: -35.363262, lon_deg: 149.165237, alt_amsl_m: 584.0}

wind: {speed_m_s: 7, from_deg: 200}   # flown in ArduCopter SITL with SIM_WIND_SPD 7, SIM_WIND_DIR 200

uav:
  start_enu_m: [0, 0, 0]   # take-off point, on the ground at the home
  altitude_m: 60           # service altitude H (Table I: 100 m)
  speed_m_s: 10            # cruise speed c_U (Table I: 50 m/s, beyond a small quadrotor)
  profile: arducopter      # limits + overheads of ArduCopter defaults (px4, paper)

radio:                     # Table I values; all may be omitted
  tx_power_w: 5            # P
  bandwidth_hz: 1.0e+6     # B
  noise_dbm: -74           # sigma^2
  carrier_hz: 35.0e+9      # f, mmWave carrier of the aerial links
  path_loss_exponent: 2    # alpha
  eta_nlos: 0.3            # NLoS attenuation factor (linear)
  eta_los_db: 2            # extra LoS attenuation of aerial links, dB
  env_x: 11.95             # X of the LoS probability
  env_y: 0.136             # Y of the LoS probability
  elevation_unit: deg      # X and Y were fit with the elevation angle in degrees

service:
  aerial_min_separation_m: 20   # never closer than this to an aerial user while serving

planner:
  algorithm: double-q      # double-q | double-q-paper | q-learning | q-learning-paper | random | exact
  timing: ruckig           # ruckig: jerk-limited legs of uav.profile; paper: d / c_U
  seed: 1
  alpha: 0.5               # learning rate alpha_L (Table I)
  gamma: 0.8               # discount (Table I)
  epsilon: 0.5             # exploration rate (Table I); double-q decays it to 0
  end: rtl                 # rtl (return to launch) or land (at the last user)

users:
  # id: unique; kind: ground (z = 0) or aerial (at least 50 m); one position
  # (enu_m or geo), one data size with its unit in the key, and the endurance time.
  - {id: cafe,     kind: ground, enu_m: [120, 40, 0],    data_mbit: 60,  endurance_s: 90}
  - {id: clubhouse, kind: ground, enu_m: [-80, 150, 0],  data_mbit: 120, endurance_s: 120}
  - {id: carpark,  kind: ground, enu_m: [-150, -60, 0],  data_mbyte: 10, endurance_s: 100}
  - {id: pits,     kind: ground, geo: {lat_deg: -35.36420, lon_deg: 149.16640, alt_m: 0},
     data_mbit: 40, endurance_s: 150}
  - {id: survey-1, kind: aerial, enu_m: [60, -120, 80],  data_mbit: 30,  endurance_s: 110}
  - {id: survey-2, kind: aerial, enu_m: [-40, -160, 90], data_mbit: 25,  endurance_s: 140}
  - {id: relay,    kind: aerial, enu_m: [170, 120, 120], data_mbit: 50,  endurance_s: 160}
  - {id: camera,   kind: aerial, enu_m: [-170, 60, 70],  data_mbit: 20,  endurance_s: 60}
