"""Hole localisation: datasets, Mask R-CNN, depth → hole poses."""
