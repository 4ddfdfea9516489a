"""Pad-class optimisation: the problem stated once (problem), three methods over it (methods), the exact
segmentation (segment), classes on a layout (classes), the local search (search) and the study's stages
(run). Writes no files and prints nothing; padopt.workflows.optimise does that."""
