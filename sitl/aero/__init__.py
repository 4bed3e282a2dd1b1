"""Aerodynamic models: table packing/interpolation and the two coefficient build-ups."""
