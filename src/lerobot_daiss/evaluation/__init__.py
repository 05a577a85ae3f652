"""The paper's evaluations in simulation: tracking, safety and the scripted clinician.

Above `sim`, `teleoperators` and `clinician`, never imported by them.
"""
