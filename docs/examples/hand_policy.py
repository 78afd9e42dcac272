"""A hand-written policy for ``python -m eval`` (docs/your-policy.md): a PD law on the errors.

python -m eval --policies docs.examples.hand_policy:make_policy --tasks paper-tracking-digital
"""

import numpy as np

# Gains per channel (z, phi, theta, psi) in the env's normalised action units per m or rad.
KP = np.array([0.3, 1.0, 1.0, 0.1])
KD = np.array([0.2, 0.3, 0.3, 0.05])


class HandPD:
    name = "hand-pd"

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions (N, 4) in [-1, 1] for observations (N, 30): e at 20-23, edot at 24-27."""
        e, edot = obs[:, 20:24], obs[:, 24:28]
        return np.clip(-KP * e - KD * edot, -1.0, 1.0)


def make_policy() -> HandPD:
    return HandPD()
