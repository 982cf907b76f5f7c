"""Analyses of a run: frequency response functions, COMTEST's performance indicators, the linear
closed-loop prediction, and the reports that combine them."""
