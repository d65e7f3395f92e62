"""Learned grasp detection: networks, grasp maps, rectangles, the network frame, datasets, training, weights."""
