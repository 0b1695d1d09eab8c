"""Cartesian working paths: lines, arcs, blended polylines, tool orientation, and the builder that chains them."""
