"""The simulated world of the Phoenix local-area navigation system.

Plant (Marco & Healey eqs 1-3, 5, 7 plus heave and thruster lag), tank and
cylinder, ST1000 sonar, gyro and depth sensor.  See sim/README.md.
"""

from sim.scenario import Scenario, ScenarioError, load_scenario
from sim.world import World, WorldEnded

__all__ = ["Scenario", "ScenarioError", "load_scenario", "World", "WorldEnded"]
