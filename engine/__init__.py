"""Engines that run the world, tactical and execution levels of a lockstep run.

``engine.inproc``: all three in one Python process (``make mission
ENGINE=inproc``); the services engine is each level's own ``python -m``
service (docs/ENGINES.md).
"""
