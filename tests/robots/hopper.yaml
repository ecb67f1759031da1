# The hopping robot in flight (Li and Montgomery; Murray, Li and Sastry, A Mathematical Introduction to
# Robotic Manipulation, 1994): leg angle psi, leg extension l, body angle theta. Swinging the leg turns
# the body the other way, by less the longer the leg (angular momentum stays zero), so swing, extend,
# swing back, retract turns the body. Written with ^, as a researcher copies it from the book.
name: hopper
state: [psi, l, theta]
parameters: {m: 1, I: 1, d: 0.5}
order: 2
strata:
  - name: flight
    fields:
      swing: [1, 0, "-m*(l + d)^2/(I + m*(l + d)^2)"]
      extend: [0, 1, 0]
tasks:
  reorient: {goal: {theta: 0.5}}
