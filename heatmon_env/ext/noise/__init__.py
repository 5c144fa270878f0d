"""Seeded measurement noise (``noise:``): what each robot measures of itself and is told of
the heats and of the others' curves, with stated standard deviations."""
