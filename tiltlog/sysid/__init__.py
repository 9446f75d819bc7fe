"""What can be learnt from a log: delay, frequency response and model fit, gyro bias and sanity."""
