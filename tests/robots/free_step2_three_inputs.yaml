name: free_step2_three_inputs
description: The free nilpotent system of step 2 on three inputs (6 states); nilpotent of order 2.
state: [x1, x2, x3, y12, y13, y23]
strata:
  - name: smooth
    fields:
      u1: {x1: 1, y12: -x2/2, y13: -x3/2}
      u2: {x2: 1, y12: x1/2, y23: -x3/2}
      u3: {x3: 1, y13: x1/2, y23: x2/2}
tasks:
  far: {goal: {x1: 0.7, x2: -1.2, x3: 0.4, y12: 1.5, y13: -0.8, y23: 0.6}}
