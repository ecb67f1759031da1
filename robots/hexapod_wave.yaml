name: hexapod_wave
description: >
  The paper's hexapod with a wave gait instead of the tripod: six legs (L1-L3 on the left, R1-R3 on
  the right), at most one lifted at a time (at least five down). Each stance leg's swing pushes the
  body along its heading at a sixth of the speed and yaws it by side * l / 6, as the tripod's groups
  do in Goodwine and Burdick Section 5; a lifted leg only swings, and can be raised. Same assumptions
  as robots/hexapod.yaml; described by a leg template (`stratplan expand` lists the 7 strata).
parameters: {l: 0.5}
state: [x, y, theta]
legs:
  names: [L1, L2, L3, R1, R2, R3]
  parameters: {side: [1, 1, 1, -1, -1, -1]}
  coordinates: [phi, h]
  contact: h
  inputs:
    swing:
      stance: {x: cos(theta)/6, y: sin(theta)/6, theta: side*l/6, phi: 1}
      air: {phi: 1}
    lift:
      air: {h: 1}
  allowed: {min_down: 5}
order: 2
tasks:
  straight: {goal: {x: 0.5, y: 0.5}, segments: 2}
  turn_in_place: {goal: {theta: 0.5}}
