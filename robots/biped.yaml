name: biped
description: >
  The biped of the paper's Figure 1: four strata in principle (both feet down S12, only foot 1 down
  S1, only foot 2 down S2, both feet off M), and M is disallowed for a kinematic walker, so it is not
  listed. The body (x, y, theta) sits between two feet a hip width 2w apart; phi1, phi2 are the leg
  angles and h1, h2 the foot heights (contacts F1: h1 = 0, F2: h2 = 0). A planted leg's swing carries
  the body along its heading and yaws it about the other foot (+w for leg 1, -w for leg 2); a lifted
  leg only swings, and its foot can be raised. Assumptions: quasi-static, point feet, no slip; in
  double support each leg's push adds, as in the paper's hexapod. This is the robot of
  docs/tutorial.md.
parameters: {w: 0.15}
state: [x, y, theta, phi1, phi2, h1, h2]
contacts:
  F1: h1
  F2: h2
order: 2
strata:
  - name: S12
    contacts: [F1, F2]
    fields:
      u1: {x: cos(theta), y: sin(theta), theta: w, phi1: 1}
      u2: {x: cos(theta), y: sin(theta), theta: -w, phi2: 1}
  - name: S1
    contacts: [F1]
    fields:
      u1: {x: cos(theta), y: sin(theta), theta: w, phi1: 1}
      u2: {phi2: 1}
      lift2: {h2: 1}
  - name: S2
    contacts: [F2]
    fields:
      u1: {phi1: 1}
      u2: {x: cos(theta), y: sin(theta), theta: -w, phi2: 1}
      lift1: {h1: 1}
tasks:
  walk: {goal: {x: 1}, segments: 2}
  step_aside: {goal: {y: 0.1}, segments: 2}
  turn: {goal: {x: 0.3, theta: 0.5}, segments: 2}
