name: octopod
description: >
  An eight-legged walker (four legs a side, contacts L1-L4, R1-R4) that keeps at least six feet down,
  so up to two legs swing together: 1 + 8 + 28 = 37 strata, described by a leg template and built
  only when a plan visits them (planning uses the 9 with at most one leg lifted, which already span).
  Each stance leg pushes the body along its heading at an eighth of the speed and yaws it by
  side * l / 8. Assumptions as for robots/hexapod_wave.yaml.
parameters: {l: 0.6}
state: [x, y, theta]
legs:
  names: [L1, L2, L3, L4, R1, R2, R3, R4]
  parameters: {side: [1, 1, 1, 1, -1, -1, -1, -1]}
  coordinates: [phi, h]
  contact: h
  inputs:
    swing:
      stance: {x: cos(theta)/8, y: sin(theta)/8, theta: side*l/8, phi: 1}
      air: {phi: 1}
    lift:
      air: {h: 1}
  allowed: {min_down: 6}
order: 2
tasks:
  forward: {goal: {x: 0.5}}
  diagonal: {goal: {x: 0.3, y: 0.2}, segments: 2}
