"""Ultrasound image analysis: what a B-mode image shows (contact, the target, the needle).

It reads images only, so the same code runs on the simulated and the real ultrasound
stream; `lerobot_daiss.procedure_monitor` feeds its features to the planner and the phase
tracker.
"""
