"""Visualisation: meshcat drawing and recording (:mod:`highfive.viz.meshcat_viz`)."""
