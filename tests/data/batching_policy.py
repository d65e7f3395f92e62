"""A cheap policy that batches (for the policy-server tests): one grasp at the depth image's
nearest pixel, the same alone or in a batch; a depth image holding NaN raises."""

from __future__ import annotations

import numpy as np

from graspbench.policies.api import ImageGrasp, Policy


class NearestPixel(Policy):
    name = "nearest-pixel"
    inputs = frozenset({"depth"})

    def predict(self, observation):
        return self.predict_batch([observation])[0]

    def predict_batch(self, observations):
        out = []
        for o in observations:
            if not np.all(np.isfinite(o.depth)):
                raise ValueError("a depth image with NaN")
            v, u = np.unravel_index(int(np.argmin(o.depth)), o.depth.shape)
            out.append([ImageGrasp(float(u), float(v), 0.0, 40.0, 1.0)])
        return out
