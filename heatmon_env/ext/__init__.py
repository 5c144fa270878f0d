"""Extensions of the world, one folder each, behind one interface (:mod:`.base`).

Each folder holds an extension's schema section (``schema.py``), its run-time modules and
its :class:`~heatmon_env.ext.base.Extension` subclass (``extension.py``); the folder's name
and its scenario section are one line of :data:`heatmon_env.ext.registry.EXTENSIONS`.
This package imports nothing, so that the scenario can read a folder's ``schema`` module
before any run-time module exists.
"""
