"""The sorting line of paper 002: parallelogram arms, the line's layout, and its simulated world."""
