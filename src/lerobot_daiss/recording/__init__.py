"""Recording datasets with the DAISS devices outside LeRobot's real-time loops
(``daiss-sim-demos``)."""
