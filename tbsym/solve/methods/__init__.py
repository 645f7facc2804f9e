"""The analyses of a case: pseudo-excitation method, Monte Carlo simulation, deterministic histories."""
