name: heisenberg
description: >
  Brockett's nonholonomic integrator x1' = u1, x2' = u2, x3' = x1 u2 - x2 u1. Nilpotent of order 2
  ([g1, g2] = (0, 0, 2) is constant), so one pass at order 2 reaches the goal exactly.
state: [x1, x2, x3]
order: 2
strata:
  - name: smooth
    contacts: []
    fields:
      u1: [1, 0, -x2]
      u2: [0, 1, x1]
tasks:
  lift:
    description: straight up the bracket direction
    goal: {x3: 1}
  corner:
    goal: {x1: 1, x2: -0.5, x3: 0.7}
  circle:
    path: {x1: "cos(2*pi*t) - 1", x2: "sin(2*pi*t)", x3: "2*pi*t"}
    segments: 8
