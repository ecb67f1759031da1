name: free_step3
description: >
  The free nilpotent system of step 3 on two inputs (5 states), METHOD-NOTES: g1 = d1,
  g2 = d2 + x1 d3 + x1^2/2 d4 + x1 x2 d5. Exact in one pass at order 3.
state: [x1, x2, x3, x4, x5]
order: 3
strata:
  - name: smooth
    fields:
      u1: [1, 0, 0, 0, 0]
      u2: [0, 1, x1, x1**2/2, x1*x2]
tasks:
  reference: {goal: {x1: 1, x2: 0.5, x3: -0.3, x4: 0.2, x5: 0.4}}
