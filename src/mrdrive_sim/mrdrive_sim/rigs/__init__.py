"""Bundled rig description files (``*.yaml``), found with importlib.resources."""
