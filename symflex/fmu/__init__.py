"""An FMI 2.0 FMU (Model Exchange and Co-Simulation in one archive) of a generated model.

``symflex generate MODEL.toml --fmu OUT.fmu`` calls :func:`build_fmu` and
:func:`write_fmu`. The archive holds

* ``modelDescription.xml`` (:mod:`symflex.fmu.description`): the states
  :math:`y, \\dot y`, the accelerations, the outputs (energy, constraint
  residuals, the ``[outputs] points``) and the parameters ``p`` by name
  (:mod:`symflex.fmu.variables`);
* ``sources/``: the CasADi-generated C of the index-1 right-hand side, the
  projections and the outputs, the Dormand-Prince integrator
  ``sfx_dopri5.c``, the FMI wrapper ``sfx_fmu.c`` with the FMI 2.0
  declarations ``sfx_fmi2.h`` (written from the standard) and the model's
  data header ``sfx_fmu_model.h``;
* ``binaries/linux64/<model>.so``, built here with gcc (:mod:`symflex.fmu.archive`).

See docs/fmu.md for how the model maps onto FMI and what is not supported.
"""

from symflex.fmu.archive import build_fmu, fmu_sources, write_fmu

__all__ = ["build_fmu", "fmu_sources", "write_fmu"]
