"""Event extraction: clean noisy single-view tracks, repair the hand, read contacts off
kinematic co-motion, and split the demonstration into rest / grasp / transport / release."""
