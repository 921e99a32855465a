"""Simulation of CasADi equations of motion with IDAS (index-reduced DAEs).

Public API::

    CasadiModel, validate_model           # the model container   (model.py)
    Formulation, build_dae, dae_functions # index reduction       (formulation.py)
    consistent_initial_values, InitialValues                    # (initial.py)
    integrate_dae, IntegrationResult      # IDAS driver           (integrate.py)
    Trajectory                            # results and files     (trajectory.py)
    simulate, summary                     # entry point           (run.py)
    project_samples, ProjectedSamples     # output projection     (projection.py)
    simulate_system, SystemRun            # System -> Trajectory  (from_system.py)
    model_setup, clear                    # per-model reuse of the setup (cache.py)
"""

from symflex.simulate.constraints import constraint_kinematics
from symflex.simulate.formulation import Formulation, build_dae, dae_functions
from symflex.simulate.initial import InitialValues, consistent_initial_values
from symflex.simulate.integrate import IntegrationResult, integrate_dae
from symflex.numeric.model import CasadiModel, validate_model
from symflex.simulate.projection import ProjectedSamples, project_samples
from symflex.simulate.run import DEFAULT_FORMULATION, simulate, summary
from symflex.simulate.from_system import (FormulationChoice, SystemRun, initial_conditions, run_model,
                                          simulate_system)
from symflex.simulate.trajectory import Trajectory

__all__ = [
    "CasadiModel", "validate_model", "Formulation", "build_dae", "constraint_kinematics", "dae_functions",
    "InitialValues", "consistent_initial_values", "IntegrationResult", "integrate_dae",
    "Trajectory", "simulate", "summary", "DEFAULT_FORMULATION", "ProjectedSamples", "project_samples",
    "FormulationChoice", "SystemRun", "simulate_system", "initial_conditions", "run_model",
]
