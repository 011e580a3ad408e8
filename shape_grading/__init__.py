"""Shape Grading: the pipeline around the pure libraries ``distortions`` and ``metrics``."""
__version__ = "0.1.0"
