"""Running a mission: the run specification, the supervisor, the launcher of
the run's processes, their fork server, CPU placement and the run folder's logs.

Importing the package imports nothing else: `run.runlog` (the log writers the
levels use) stays a leaf module.
"""
