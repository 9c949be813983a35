"""Robot models and their constants."""
