"""An example graspbench policy plugin (see docs/policy-api.md)."""
