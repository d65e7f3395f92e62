"""An example graspbench policy plugin (see README: "Writing a policy plugin")."""
