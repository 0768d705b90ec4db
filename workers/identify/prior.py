"""A classifier's belief about the code, as a prior that reorders the camera path's codes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from morphid.schemas.morphology import LEG_PAIRS, LegCode


@dataclass(frozen=True)
class Prior:
    """Log-probabilities of a classifier's heads: leg pattern (30) and six joints (6, 12)."""

    leg: np.ndarray  # (30,)
    joints: np.ndarray  # (6, 12)

    def cost(self, leg1: LegCode, leg2: LegCode) -> float:
        """-log of the prior of the code with these right legs, nats."""
        joints = (*leg1.joints, *leg2.joints)
        return -float(
            self.leg[LEG_PAIRS.index((leg1.face, leg2.face))] + sum(self.joints[h, c] for h, c in enumerate(joints))
        )
