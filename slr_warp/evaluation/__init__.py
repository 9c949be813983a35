"""Evaluation of trained policies: velocity-tracking metrics (LVTE, AVTE) and their tables."""
