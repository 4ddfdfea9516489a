"""Calibration: fit a layout's named assumptions to measured (or published) stiffness along its rails, an
inverse problem over the static evaluator (the layer above padopt.fe)."""
