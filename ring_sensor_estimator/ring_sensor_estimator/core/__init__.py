"""ROS-free mathematics of the estimator: spectral line estimate, sliding window with gap
detection, model-table inversion to stiffness, grip mapping and calibration."""
