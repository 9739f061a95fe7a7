"""`nlverify design damping`: a spec's controller replaced by the §2.3.3 nonlinear-damping
law, written as a new spec that validates (whole, then renamed into place)."""

from __future__ import annotations

import dataclasses
import os
import tempfile
from pathlib import Path
from typing import Any

from nlverify.design.gain import GainChoice, parse_poles, parse_weights
from nlverify.errors import ModelError, NlverifyError, UsageError
from nlverify.expr.functions import RESERVED_NAMES

DEFAULT_GAIN_NAME = "delta"


@dataclasses.dataclass(frozen=True)
class WrittenDesign:
    """What was designed and where it was written."""

    source: str
    output: str
    name: str
    method: str
    K: list[float]
    poles: list[complex]
    P: list[list[float]]
    phi: str
    controller: str
    gain_parameter: str
    checks: list[str]
    header: list[str]

    def to_json(self) -> dict[str, Any]:
        return {"source": self.source, "output": self.output, "name": self.name,
                "method": self.method, "K": self.K,
                "poles": [[p.real, p.imag] for p in self.poles], "P": self.P,
                "phi": self.phi, "controller": self.controller,
                "gain_parameter": self.gain_parameter, "checks": self.checks}


def gain_choice(poles: str | None, lqr_q: str | None, lqr_r: float | None) -> GainChoice:
    """How K is chosen from ``--poles``, ``--lqr-q`` and ``--lqr-r`` (default LQR with
    Q = I, R = 1).

    Raises
    ------
    UsageError
        When the poles and an LQR weight are both given, or one does not parse.
    """
    if poles is not None and (lqr_q is not None or lqr_r is not None):
        raise UsageError("give --poles or the LQR weights (--lqr-q, --lqr-r), not both")
    if poles is not None:
        return GainChoice(poles=parse_poles(poles))
    return GainChoice(lqr_q=parse_weights(lqr_q) if lqr_q is not None else None,
                      lqr_r=1.0 if lqr_r is None else lqr_r)


def design_damping_file(spec: str, output: str, choice: GainChoice, *,
                        gain_name: str = DEFAULT_GAIN_NAME, force: bool = False,
                        samples: int = 4000) -> WrittenDesign:
    """Design the nonlinear-damping controller for the plant of ``spec`` and write the new
    spec to ``output``.

    Raises
    ------
    SpecError, ModelError, UsageError
        For a plant outside the supported form, no constructible bound, bad options or an
        output path that would overwrite the input; nothing is written.
    """
    import sympy as sp

    from nlverify.design.damping import design_damping
    from nlverify.design.form import canonical_form
    from nlverify.design.gain import linear_design
    from nlverify.design.spec_out import designed_spec_text
    from nlverify.model.build import field_path
    from nlverify.pipeline import prepare
    from nlverify.spec.load import load_spec_file

    _check_output(spec, output, force)
    loaded = load_spec_file(spec)
    _check_gain_name(loaded, gain_name)
    prepared = prepare(spec)
    plant = canonical_form(prepared.loaded, prepared.system)
    linear = linear_design(plant.A, plant.b, choice)
    try:
        design = design_damping(plant, linear, sp.Symbol(gain_name, real=True),
                                samples=samples, seed=prepared.loaded.spec.seed)
        text, controller, header = designed_spec_text(prepared.loaded, design, gain_name)
    except ModelError as exc:  # located like every spec error: FILE:LINE:COL: field: ...
        raise prepared.loaded.error(exc.message, field_path(exc.field)) from None
    _write_validated(text, output)
    from nlverify.design.printer import spec_text

    return WrittenDesign(
        source=spec, output=output, name=f"{loaded.spec.name}-damping",
        method=linear.method, K=[float(k) for k in linear.K],
        poles=[complex(p) for p in linear.poles], P=linear.P.tolist(),
        phi=spec_text(design.phi), controller=controller, gain_parameter=gain_name,
        checks=[design.beta_sign.describe(), design.bound_check.describe()], header=header)


def _check_output(spec: str, output: str, force: bool) -> None:
    out = Path(output)
    if out.exists() and Path(spec).exists() and os.path.samefile(out, spec):
        raise UsageError(f"-o {output}: that is the input spec; the design is written to a "
                         "new file and never overwrites its input")
    if out.exists() and not force:
        raise UsageError(f"-o {output}: the file exists (give --force to replace it)")
    if out.is_dir():
        raise UsageError(f"-o {output}: is a directory")
    if not out.parent.exists() and str(out.parent) not in ("", "."):
        raise UsageError(f"-o {output}: the directory {out.parent} does not exist")


def _check_gain_name(loaded: Any, name: str) -> None:
    from nlverify.expr.syntax import is_valid_identifier
    from nlverify.model.build import declared_names

    if not is_valid_identifier(name) or name in RESERVED_NAMES or name in ("r", "e", "u"):
        raise UsageError(f"--gain-parameter {name}: not a usable parameter name")
    taken = declared_names(loaded) - set(loaded.spec.parameters)
    if name in taken:
        raise UsageError(f"--gain-parameter {name}: the spec already uses '{name}' for "
                         "something other than a top-level parameter (choose another name)")


def _write_validated(text: str, output: str) -> None:
    """Write ``text`` beside ``output``, validate it as a spec there, then rename it over
    ``output``: a failure leaves nothing behind."""
    from nlverify.pipeline import prepare

    out = Path(output)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".yaml",
                               dir=str(out.parent) if str(out.parent) else ".")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        try:
            prepare(tmp)
        except NlverifyError as exc:
            raise NlverifyError(f"the designed spec does not validate ({exc}); nothing was "
                                "written") from None
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
