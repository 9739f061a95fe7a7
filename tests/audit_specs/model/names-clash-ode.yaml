nlverify: 1
name: audit-names-clash-ode
title: "A controller state named like the measured signal (y_meas)"
description: >
  y' = -y + u with the PI law written as an ODE whose state is called y_meas:
  y_meas' = r - y_hat, u = 2 (r - y_hat) + y_meas (y in the controller is y_hat = y + u2).
plant:
  states: {y: 0}
  outputs: {y: y}
  dynamics: {y: "-y + u"}
controller:
  ode:
    states: {y_meas: 0}
    dynamics: {y_meas: "r - y"}
    output: "2*(r - y) + y_meas"
disturbances: {u1: {bound: 0.1}, u2: {bound: 0.1}}
reference: {step: 1.0}
checks: [structure]
