uav: {altitude_m: 100}
users: []
