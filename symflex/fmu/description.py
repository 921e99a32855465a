"""``modelDescription.xml`` of the FMU (FMI 2.0), written as text in a fixed order.

The file is a function of the variables and the model only (no date, no
host name, no path), so the same model gives the same bytes.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

from symflex.fmu.variables import UNITS, Variable

__all__ = ["Structure", "model_description"]

_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Structure:
    """The dependencies of ModelStructure, as value references of the knowns (states, inputs).

    ``None`` for an unknown means "depends on all knowns" (the attribute is
    left out): used for anything that reads the time, which is not among the
    listed variables.
    """

    outputs: dict[int, tuple[int, ...] | None]
    derivatives: dict[int, tuple[int, ...] | None]


def _number(v: float) -> str:
    """A double in the shortest text that reads back to the same value."""
    return repr(float(v))


def _unknown(vr: int, deps: tuple[int, ...] | None) -> str:
    if deps is None:
        return f'    <Unknown index="{vr + 1}"/>'
    return f'    <Unknown index="{vr + 1}" dependencies="{" ".join(str(d + 1) for d in deps)}"/>'


def _variable(v: Variable) -> str:
    attrs = [f'name={quoteattr(v.name)}', f'valueReference="{v.vr}"', f'description={quoteattr(v.description)}',
             f'causality="{v.causality}"', f'variability="{v.variability}"']
    if v.initial is not None:
        attrs.append(f'initial="{v.initial}"')
    real = []
    if v.unit is not None:
        real.append(f'unit={quoteattr(v.unit)}')
    if v.derivative is not None:
        real.append(f'derivative="{v.derivative + 1}"')
    if v.start is not None:
        real.append(f'start="{_number(v.start)}"')
    return (f'    <ScalarVariable {" ".join(attrs)}>\n'
            f'      <Real{"".join(" " + a for a in real)}/>\n'
            f'    </ScalarVariable>')


def model_description(*, model_name: str, identifier: str, guid: str, description: str, version: str,
                      variables: list[Variable], structure: Structure, t_end: float,
                      tolerance: float, step: float) -> str:
    """The text of ``modelDescription.xml``.

    Parameters
    ----------
    model_name, identifier : str
        The model's name; the C identifier of the binary (``binaries/linux64/<identifier>.so``).
    guid : str
        The FMU's GUID (checked by ``fmi2Instantiate``).
    variables : list of Variable
        In value-reference order.
    structure : Structure
    t_end, tolerance, step : float
        The DefaultExperiment (the model file's ``[simulation]``).
    """
    # The one translation unit that includes the others (generated functions, integrator, wrapper).
    sources = f'    <SourceFiles>\n      <File name="{identifier}_fmu.c"/>\n    </SourceFiles>'
    used = sorted({v.unit for v in variables if v.unit is not None})
    units = []
    for u in used:
        if u not in UNITS:   # a unit text of the model file's own (an input's annotation): named only
            units.append(f'    <Unit name={quoteattr(u)}/>')
            continue
        exps = " ".join(f'{b}="{UNITS[u][b]}"' for b in _BASE_UNITS if b in UNITS[u])
        units.append(f'    <Unit name={quoteattr(u)}>\n      <BaseUnit {exps}/>\n    </Unit>')
    common = f'modelIdentifier="{identifier}" canNotUseMemoryManagementFunctions="false" ' \
             'canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"'
    initial = [v for v in variables
               if (v.causality == "output" and v.initial in ("approx", "calculated"))
               or (v.derivative is not None and v.initial in ("approx", "calculated"))]
    # States with initial approx are initial unknowns too (their derivative lists them).
    state_vrs = {v.derivative for v in variables if v.derivative is not None}
    initial += [v for v in variables if v.vr in state_vrs and v.initial in ("approx", "calculated")]
    initial = sorted({v.vr: v for v in initial}.values(), key=lambda v: v.vr)
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(model_name)} guid="{guid}"',
        f'  description={quoteattr(description)}',
        f'  generationTool={quoteattr("symflex " + version)} variableNamingConvention="structured"',
        '  numberOfEventIndicators="0">',
        f'  <ModelExchange {common} completedIntegratorStepNotNeeded="true">', sources, '  </ModelExchange>',
        f'  <CoSimulation {common} canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false"'
        ' maxOutputDerivativeOrder="0" canRunAsynchronuously="false">', sources, '  </CoSimulation>',
        '  <UnitDefinitions>', *units, '  </UnitDefinitions>',
        f'  <DefaultExperiment startTime="0.0" stopTime="{_number(t_end)}" tolerance="{_number(tolerance)}"'
        f' stepSize="{_number(step)}"/>',
        '  <ModelVariables>', *(_variable(v) for v in variables), '  </ModelVariables>',
        '  <ModelStructure>',
        '   <Outputs>', *(_unknown(vr, d) for vr, d in structure.outputs.items()), '   </Outputs>',
        '   <Derivatives>', *(_unknown(vr, d) for vr, d in structure.derivatives.items()), '   </Derivatives>',
        '   <InitialUnknowns>', *(f'    <Unknown index="{v.vr + 1}"/>' for v in initial), '   </InitialUnknowns>',
        '  </ModelStructure>',
        '</fmiModelDescription>',
        '',
    ]
    if not units:
        lines.remove('  <UnitDefinitions>')
        lines.remove('  </UnitDefinitions>')
    return "\n".join(lines)
