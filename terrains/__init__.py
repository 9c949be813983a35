"""Heightfield terrain generation, curriculum and USD scene export."""
