"""Visualisation: renders, plots, reports and the live browser view."""
