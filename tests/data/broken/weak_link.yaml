# every value in range, but the link budget underflows: SNR 1e-41, rate 0 bit/s
uav: {altitude_m: 10000}
radio: {tx_power_w: 1.0e-6, noise_dbm: 60, bandwidth_hz: 1000, path_loss_exponent: 8}
users:
  - {id: far, kind: ground, enu_m: [0, 0, 0], data_mbit: 1, endurance_s: 5}
