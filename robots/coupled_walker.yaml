name: coupled_walker
description: >
  A two-group walker whose strata are coupled: with group 1 (contact A) planted, swinging group 2
  drags a tether coordinate z at a rate proportional to x, so [S12.u1, S1.u2] = d/dz is not zero.
  Nilpotent of order 2 in the merged fields of all strata, so exact switching (one free nilpotent
  algebra over the merged fields, moves alternating strata) steers it in one pass; the paper's
  blocks, executed one after another, leave the coupling error; rapid switching shrinks it.
  Assumptions: quasi-static, additive leg contributions, an invented tether for the coupling.
state: [x, y, z, phi1, phi2, h1, h2]
contacts: {A: h1, B: h2}
strata:
  - name: S12
    contacts: [A, B]
    fields:
      u1: {x: 1, phi1: 1}
      u2: {y: 1, phi2: 1}
  - name: S1
    contacts: [A]
    fields:
      u1: {x: 1, phi1: 1}
      u2: {phi2: 1, z: x}
      u4: {h2: 1}
  - name: S2
    contacts: [B]
    fields:
      u1: {phi1: 1}
      u2: {y: 1, phi2: 1}
      u3: {h1: 1}
tasks:
  reach: {goal: {x: 1, y: 0.5, z: 0.4}}
  square:
    path: {x: "sin(2*pi*t)", y: "1 - cos(2*pi*t)", z: "0.3*t"}
    segments: 8
