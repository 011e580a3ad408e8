"""The study app's routes, one router per concern: ``pages`` (the study and admin pages),
``meshes`` (mesh buffers), ``participant`` (the participant's API), ``admin`` (the operator's)."""
