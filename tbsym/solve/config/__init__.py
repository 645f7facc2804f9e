"""Case files: validation of a case into the model's specifications, every default filled in."""
