"""Batteries and charging stations (``energy:``): schema, limits, the batteries, the env hooks.

The energy row of the safety layer and its QP order live with the other rows in
:mod:`heatmon_env.safety` (``energy_row.py``, ``energy_qp.py``)."""
