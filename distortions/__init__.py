"""Distortions of the Shape Grading dataset (SPEC §2): mesh in, mesh out."""
