"""Grasp policies: the API (``api``), discovery (``registry``) and the built-in baselines."""

from graspbench.policies.api import Grasp, ImageGrasp, Policy, PoseGrasp

__all__ = ["Grasp", "ImageGrasp", "Policy", "PoseGrasp"]
