"""Online estimator of finger/beam stiffness, normalized force level and grip force from the ring sensor's accelerometer."""
