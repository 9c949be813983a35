"""Batched Newton environments."""
