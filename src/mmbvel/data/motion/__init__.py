"""Bundled motion logs of real vehicles, to drive simulations (see ATTRIBUTION.md)."""
