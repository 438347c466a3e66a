"""Learning: the grasp dataset and views, the training loop, the two training stages, on-generator
sampling and its re-simulation."""
