"""The simulated cell: physics, the arms and their motion, the gripper, cameras, depth noise, suites, scenes."""
