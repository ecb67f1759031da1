name: car
description: >
  Kinematic car with steering angle (rear-axle reference point, wheelbase 1): x' = cos(theta) u1,
  y' = sin(theta) u1, theta' = tan(phi) u1, phi' = u2. Not nilpotent; needs brackets of degree 3 to
  span, so `order: 3`, iterated (METHOD-NOTES: .5, .255, 8.3e-3, 6.5e-5, 2.3e-8 to (0, .5, 0, 0)).
state: [x, y, theta, phi]
order: 3
strata:
  - name: smooth
    fields:
      drive: [cos(theta), sin(theta), tan(phi), 0]
      steer: [0, 0, 0, 1]
tasks:
  sideways: {goal: {y: 0.5}}
  park: {goal: {x: 1, y: 0.5}, segments: 2}
