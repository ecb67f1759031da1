# The car with one trailer exactly as issue 12 gives it: no limits, nothing but the goal. The tests of
# the refinement and the benchmark's far-goal study both plan it (robots/car_trailer.yaml is the
# library's version, with a steering limit).
name: car_trailer
parameters: {L: 1, d: 1}
state: [x, y, theta, phi, theta1]
order: 4
strata:
  - name: smooth
    fields:
      drive: [cos(theta), sin(theta), tan(phi)/L, 0, sin(theta - theta1)/d]
      steer: [0, 0, 0, 1, 0]
tasks:
  sideways: {goal: {y: 0.5}}
