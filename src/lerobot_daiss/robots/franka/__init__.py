"""The real arms: FR3 through franky-control, Panda through panda-python, one control loop."""
