"""The physical model: vehicles, train, 3D frame bridge, the coupled train–bridge system and its outputs, and the paper's default values."""
