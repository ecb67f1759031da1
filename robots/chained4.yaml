name: chained4
description: >
  Chained form with 4 states (the kinematic car in Murray-Sastry coordinates): x1' = u1, x2' = u2,
  x3' = x2 u1, x4' = x3 u1. Nilpotent of order 3, so `order: 3` steers it exactly in one pass;
  at order 2 the extended system cannot span (x4 needs [u1,[u1,u2]]).
state: [x1, x2, x3, x4]
order: 3
strata:
  - name: smooth
    fields:
      u1: [1, 0, x2, x3]
      u2: [0, 1, 0, 0]
tasks:
  park: {goal: {x3: 0.5, x4: -0.3}}
  reach: {goal: {x1: 1, x2: -0.4, x3: 0.3, x4: 0.2}}
