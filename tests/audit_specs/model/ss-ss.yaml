nlverify: 1
name: audit-ss-ss
title: "The tf2-tf2 loop in observable canonical state-space realizations"
description: >
  P and C of tf2-tf2.yaml in observable canonical form (a realization different from
  the controllable one tf2ss builds): the states differ, the loop's poles and transfer
  functions must not.
plant:
  class: L
  P: {ss: {A: [[-1, 1], [2, 0]], B: [[1], [3]], C: [[1, 0]]}}
  F: ["0"]
controller:
  ss: {A: [[-2, 1], [-5, 0]], B: [[-2], [-18]], C: [[1, 0]], D: [[4]]}
disturbances:
  u1: {bound: 0.3}
  u2: {bound: 0.2}
reference: {step: 1.5}
checks: [structure]
