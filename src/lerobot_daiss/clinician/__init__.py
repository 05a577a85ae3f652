"""The scripted clinician: a seeded expert that completes the procedure from observations.

It is the operator behind the leader's ``sim`` backend and the expert the evaluations
score; it reads what the system observes (`procedure_monitor.ProcedureState`), never
simulator ground truth. Modules: `scripted_clinician` (the state machine, one method per
step), `lesion_view` (what it reads from the ultrasound sightings) and `config_clinician`
(its settings).
"""
