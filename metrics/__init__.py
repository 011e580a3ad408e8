"""Shape metrics (SPEC §4, §5): (test mesh, reference mesh) in, number out."""
