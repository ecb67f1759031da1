# Found by writing a rolling robot (stop 33): two fields whose brackets up to degree 3 lose rank at
# the origin (u = psi = 0 for every x, y, v: rank 4 of 5, the direction u + y missing) and span at
# degree 5 there, at degree 3 nearby. From the origin the point a pass reaches jumps by 0.5 when its
# aim moves by 5e-7 across u = 0 or y = 0: the inputs change branch. The aim correction's differences
# were taken there; its Newton step sent the pass through a near-pole of 1/cos(u), whose P. Hall
# coordinates the ODE fallback integrated until the 30 s ran out (exit 1, no pass kept).
name: singular_start
state: [u, v, x, y, psi]
order: 5
strata:
  - name: rolling
    fields:
      a: [1, 0, 0, -cos(psi), 0]
      b: [0, 1/cos(u), -sin(psi), 0, -tan(u)]
tasks:
  shift: {goal: {x: 0.5}}
