"""Experiment helpers behind the lessons (training grids, held-out success, visitation maps)."""
