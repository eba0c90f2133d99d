"""Scenarios: complete, named set-ups reproduced from other projects (layer 4: may use every layer below).

* :mod:`harvest_servo.scenarios.visp_4pts`: ViSP's tutorial-ibvs-4pts (IBVS of a 4-point square, free-flying
  camera), with ViSP's loop order and documented iteration counts.
"""
