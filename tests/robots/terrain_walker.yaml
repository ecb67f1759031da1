name: terrain_walker
description: >
  The biped of robots/biped.yaml on ground that is not flat: the ground's height is s*sin(x), and the
  foot heights z1, z2 are measured from a level, so the contacts are z1 - s*sin(x) and z2 - s*sin(x).
  A planted leg's push carries the body along its heading and, to keep both planted feet on the
  ground, raises the feet with the ground's slope (s*cos(x)*cos(theta) per unit of x). A straight
  line between two points on the ground leaves it (it runs below the crest of sin), so a goal's way
  is kept on the ground (stratplan.planning.paths.ContactPath).
parameters: {w: 0.2, s: 0.1}
state: [x, y, theta, a1, a2, z1, z2]
contacts:
  L: z1 - s*sin(x)
  R: z2 - s*sin(x)
strata:
  - name: both
    contacts: [L, R]
    fields:
      p1: {x: cos(theta), y: sin(theta), theta: w, a1: 1, z1: s*cos(x)*cos(theta), z2: s*cos(x)*cos(theta)}
      p2: {x: cos(theta), y: sin(theta), theta: -w, a2: 1, z1: s*cos(x)*cos(theta), z2: s*cos(x)*cos(theta)}
  - name: left
    contacts: [L]
    fields:
      p1: {x: cos(theta), y: sin(theta), theta: w, a1: 1, z1: s*cos(x)*cos(theta), z2: s*cos(x)*cos(theta)}
      p2: {a2: 1}
      lift: {z2: 1}
  - name: right
    contacts: [R]
    fields:
      p1: {a1: 1}
      p2: {x: cos(theta), y: sin(theta), theta: -w, a2: 1, z1: s*cos(x)*cos(theta), z2: s*cos(x)*cos(theta)}
      lift: {z1: 1}
tasks:
  over_the_crest: {goal: {x: 2, z1: 0.1*sin(2), z2: 0.1*sin(2)}, segments: 2}
