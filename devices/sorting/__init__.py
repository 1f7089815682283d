"""The sorting line of paper 002: parallelogram arms (kinematics, simulator) and the line's layout; its
simulated world is `worlds.sorting`."""
