"""Post-processing of a result: extremes and first passage, ride comfort, the running-safety assessment."""
