"""Hole localisation: synthetic and labelme datasets, the Mask R-CNN hole detector, and the
3-D hole poses from masks and depth."""
