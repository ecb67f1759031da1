name: hexapod
description: >
  The kinematic hexapod of Goodwine and Burdick (1997), Section 5, adapted from Kelly and Murray:
  a tripod gait alternating legs 1-4-5 (angle phi1, height h1, contact A) with legs 2-3-6 (angle
  phi2, height h2, contact B). u1 and u2 swing the leg groups; with a group planted its swing
  drives the body (x, y, theta) through the no-slip constraint, with lever arm l. u3 and u4 lift
  the groups. Bottom stratum S12: both groups down; S1: only 1-4-5 down; S2: only 2-3-6 down.
  Assumptions: quasi-static, point feet, no slip, legs massless; both groups lifted is not allowed.
parameters: {l: 0.5}
state: [x, y, theta, phi1, phi2, h1, h2]
contacts:
  A: h1
  B: h2
order: 2
strata:
  - name: S12
    contacts: [A, B]
    fields:
      u1: [cos(theta), sin(theta), l, 1, 0, 0, 0]
      u2: [cos(theta), sin(theta), -l, 0, 1, 0, 0]
  - name: S1
    contacts: [A]
    fields:
      u1: {x: cos(theta), y: sin(theta), theta: l, phi1: 1}
      u2: {phi2: 1}
      u4: {h2: 1}
  - name: S2
    contacts: [B]
    fields:
      u1: {phi1: 1}
      u2: {x: cos(theta), y: sin(theta), theta: -l, phi2: 1}
      u3: {h1: 1}
drawing:   # where the animation draws each leg group: the middle foot of the group, 0.3 aside
  feet:
    A: [x - 0.3*sin(theta) + 0.1*cos(theta + phi1), y + 0.3*cos(theta) + 0.1*sin(theta + phi1)]
    B: [x + 0.3*sin(theta) + 0.1*cos(theta + phi2), y - 0.3*cos(theta) + 0.1*sin(theta + phi2)]
tasks:
  straight:
    description: Figure 3, a straight line to (1, 1) in four segments
    goal: {x: 1, y: 1}
    segments: 4
    fixed_segments: true  # the paper's scheme, as in its figures
  ellipse:
    description: Figure 4, an ellipse at constant orientation
    path: {x: "cos(2*pi*t) - 1", y: "0.5*sin(2*pi*t)"}
    segments: 20
    fixed_segments: true  # the paper's scheme, as in its figures
  ellipse_fine:
    description: Figure 5, the same ellipse with a smaller step
    path: {x: "cos(2*pi*t) - 1", y: "0.5*sin(2*pi*t)"}
    segments: 40
    fixed_segments: true  # the paper's scheme, as in its figures
  ellipse_rotating:
    description: Figures 6 and 7, the ellipse while rotating at a constant rate (one turn)
    path: {x: "cos(2*pi*t) - 1", y: "0.5*sin(2*pi*t)", theta: "2*pi*t"}
    segments: 40
    fixed_segments: true  # the paper's scheme, as in its figures
