name: chained5
description: >
  Chained form with 5 states: x1' = u1, x2' = u2, x3' = x2 u1, x4' = x3 u1, x5' = x4 u1.
  Nilpotent of order 4 (a car with one trailer in chained coordinates); `order: 4` is exact.
state: [x1, x2, x3, x4, x5]
order: 4
strata:
  - name: smooth
    fields:
      u1: [1, 0, x2, x3, x4]
      u2: [0, 1, 0, 0, 0]
tasks:
  reach: {goal: {x1: 0.8, x2: 0.3, x3: -0.2, x4: 0.25, x5: 0.1}}
