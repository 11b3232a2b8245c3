"""Tactical level of the NPS Phoenix local-area navigation (Marco & Healey,
AUV '96, sections 4-6): sonar manager, segmentation (Figure 3), cylinder test
(Figure 4), relative position (eqs 19-21) and the tactical navigator."""

from tactical.errors import TacticalError, TacticalInputError, TacticalParamError
from tactical.params import TacticalParams

__all__ = ["TacticalError", "TacticalInputError", "TacticalParamError", "TacticalParams",
           "TacticalNavigator"]


def __getattr__(name):
    if name == "TacticalNavigator":
        from tactical.navigator import TacticalNavigator
        return TacticalNavigator
    raise AttributeError(name)
