name: stratified_step3
description: >
  A nilpotent body under a two-group gait: with both groups down the swings drive a chained-form
  body (x, y, z, w) of step 3; each group swings alone in the air. Decoupled, nilpotent of order 3.
state: [x, y, z, w, phi1, phi2, h1, h2]
contacts: {A: h1, B: h2}
order: 3
strata:
  - name: S12
    contacts: [A, B]
    fields:
      u1: {x: 1, z: y, w: z, phi1: 1}
      u2: {y: 1, phi2: 1}
  - name: S1
    contacts: [A]
    fields:
      u1: {x: 1, z: y, w: z, phi1: 1}
      u2: {phi2: 1}
      u4: {h2: 1}
  - name: S2
    contacts: [B]
    fields:
      u1: {phi1: 1}
      u2: {y: 1, phi2: 1}
      u3: {h1: 1}
tasks:
  reach: {goal: {x: 0.6, y: -0.3, z: 0.4, w: -0.25, phi1: 0.2, phi2: 0.1}}
