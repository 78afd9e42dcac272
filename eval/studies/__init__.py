"""Studies that justify a design choice, kept apart from the commands users run (STYLE.md,
"Commands and studies"). Each prints the table of the doc page it justifies:

- ``python -m eval.studies.integration_study``: the step sizes of the ideal and digital settings
  (docs/integration.md);
- ``python -m eval.studies.actuator_authority``: why the default rotors are reversible
  (docs/actuators.md);
- ``python -m eval.studies.residual_authority``: the residual agents' per-channel authority and
  period (docs/residual.md).
"""
