"""Example plug-in controllers for the AACAS game (run each module with ``python -m``)."""
