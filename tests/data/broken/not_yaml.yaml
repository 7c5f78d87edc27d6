users: [ {id: u1, kind: ground
