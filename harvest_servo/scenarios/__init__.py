"""Scenarios: complete, named set-ups (layer 4: may use every layer below, nothing above).

* :mod:`harvest_servo.scenarios.visp_4pts`: ViSP's tutorial-ibvs-4pts (IBVS of a 4-point square, free-flying
  camera), with ViSP's loop order and documented iteration counts.
* :mod:`harvest_servo.scenarios.citrus`: the citrus system of Mehta 2016 assembled from stages.
"""
