"""Shared test set-up: headless matplotlib, no windows."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
