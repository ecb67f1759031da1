name: nilpotent_hexapod
description: >
  A hexapod-like stratified robot that is nilpotent of order 2 on every stratum and decoupled:
  the two leg groups drive x and y, and their bracket [u1, u2] = 2 d/dz. The one-pass planner is exact.
state: [x, y, z, phi1, phi2, h1, h2]
contacts: {A: h1, B: h2}
strata:
  - name: S12
    contacts: [A, B]
    fields:
      u1: {x: 1, z: -y, phi1: 1}
      u2: {y: 1, z: x, phi2: 1}
  - name: S1
    contacts: [A]
    fields:
      u1: {x: 1, z: -y, phi1: 1}
      u2: {phi2: 1}
      u4: {h2: 1}
  - name: S2
    contacts: [B]
    fields:
      u1: {phi1: 1}
      u2: {y: 1, z: x, phi2: 1}
      u3: {h1: 1}
tasks:
  corner: {goal: {x: 1, y: -0.5, z: 0.8, phi1: 0.3, phi2: -0.2}}
