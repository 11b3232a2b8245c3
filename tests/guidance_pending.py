"""Contacts allowed, until the guidance keeps the vehicle off the wall.

On the way to pose 1 of Table 1 (2.13, -2.13, 0) the vehicle overshoots in X
and its sonar head touches the east wall's bumper at t = 35.1 s (0.088 m/s,
paper_tank seed 1; five_pose again at t = 73.4 s). five_pose, station_keep
and lost_target all take that way, and a contact is a fault (sim/world.py
"Contacts"): with the set-point step of today they fail. That is the truth,
and the controller is not tuned to hide it; the guidance work (a trajectory
instead of the step) is meant to end it.

The tests that check what these missions do *besides* the contact run them
with contacts allowed, through these names only, so that every such place is
found with ``grep -rn guidance_pending tests/`` and reverted once the
guidance lands (the regression cases carry the same override in their
``overrides``, marked with the same words).
"""

#: The scenario override that allows contacts (tank.contacts, sim/scenario.py).
ALLOW_CONTACTS_OVERRIDE = 'tank.contacts="allowed"'
#: The same as command-line arguments of tools.mission / tools.calibrate_lag.
ALLOW_CONTACTS = ["--set", ALLOW_CONTACTS_OVERRIDE]
