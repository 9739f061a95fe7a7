"""``--set NAME=VALUE``: what a user varies, applied to a spec with the spec's own validation.

A NAME is one of

- a parameter of the spec (``theta_hat``, ``beta``): its value is passed to the model builder;
- a short name: ``rate_hz`` and ``method`` (the controller's sampling), ``r`` (the
  reference: a number is a step, text an expression of t);
- ``CHANNEL.FIELD`` for a disturbance (``u2.bound``, ``d.initial_bound``);
- any dotted path into the spec (``controller.sampling.rate_hz``).

Everything but a parameter is written into the spec's data, which is then validated as a
whole, so an override is refused exactly as the same value written in the file would be.
The stored spec text stays the file's: a run records its overrides beside it.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import pydantic

from nlverify.errors import UsageError
from nlverify.spec.load import LoadedSpec, validation_error
from nlverify.spec.lti_file import resolve_lti_files
from nlverify.spec.models import Spec
from nlverify.spec.sets import Value
from nlverify.spec.yamlsafe import load_yaml

SHORT_NAMES: dict[str, tuple[str, ...]] = {
    "rate_hz": ("controller", "sampling", "rate_hz"),
    "method": ("controller", "sampling", "method"),
    "sampling.rate_hz": ("controller", "sampling", "rate_hz"),
    "sampling.method": ("controller", "sampling", "method"),
}
@dataclasses.dataclass(frozen=True)
class Applied:
    """A spec with its overrides: the spec to build and the parameter values to pass."""

    loaded: LoadedSpec
    parameters: dict[str, float]


def parameter_names(spec: Spec) -> set[str]:
    return set(spec.parameters) | set(spec.plant.parameters)


def apply_overrides(loaded: LoadedSpec, overrides: Sequence[tuple[str, Value]] | Mapping[
        str, Value]) -> Applied:
    """Apply ``--set`` overrides to a loaded spec.

    Raises
    ------
    UsageError
        When a name is neither a parameter nor a field of the spec, or the overridden spec
        does not validate (the message names the override and the field).
    """
    pairs = list(overrides.items()) if isinstance(overrides, Mapping) else list(overrides)
    if not pairs:
        return Applied(loaded, {})
    parameters = parameter_names(loaded.spec)
    values: dict[str, float] = {}
    tree: Any = None
    for name, value in pairs:
        if name in parameters:
            if not isinstance(value, float | int):
                raise UsageError(f"--set {name}={value}: the parameter {name} takes a number")
            values[name] = float(value)
            continue
        if tree is None:
            tree = copy.deepcopy(load_yaml(loaded.text, loaded.file)[0])
        _write(tree, _path(name, tree, parameters), value, name)
    if tree is None:
        return Applied(loaded, values)
    try:  # the files named by {from: ...} are read again, as when the spec loaded
        spec = Spec.model_validate(resolve_lti_files(tree, loaded.file))
    except pydantic.ValidationError as exc:
        # the spec's own messages, with the field path cleaned as for the file itself
        error = validation_error(exc, tree, {}, loaded.file)
        given = " ".join(f"--set {n}={v:g}" if isinstance(v, float) else f"--set {n}={v}"
                         for n, v in pairs)
        raise UsageError(f"{given}: {error.field}: {error.message}"
                         + (f" ({error.hint})" if error.hint else "")) from None
    return Applied(dataclasses.replace(loaded, spec=spec), values)


def _path(name: str, tree: Any, parameters: set[str]) -> tuple[str, ...]:
    if name in SHORT_NAMES:
        return SHORT_NAMES[name]
    if name == "r":
        return ("reference",)
    parts = tuple(name.split("."))
    disturbances = tree.get("disturbances") or {}
    if len(parts) == 2 and (parts[0] in disturbances or parts[0] in ("u1", "u2")):
        return ("disturbances", *parts)
    if len(parts) >= 2 and parts[0] in tree:
        return parts
    known = ", ".join(sorted(parameters)) or "none"
    channels = ", ".join(f"{c}.bound" for c in disturbances) or "none"
    raise UsageError(f"--set {name}: not a parameter of the spec (parameters: {known}) nor "
                     f"a field it can vary (rate_hz, method, r, {channels}, or a dotted "
                     "path such as controller.sampling.rate_hz)")


def _write(tree: dict[str, Any], path: tuple[str, ...], value: Value, name: str) -> None:
    if path == ("reference",):
        tree["reference"] = {"step": value} if isinstance(value, float) else {"expr": value}
        return
    node = tree
    for part in path[:-1]:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise UsageError(f"--set {name}: {'.'.join(path)} is not a field of this spec "
                             f"({part} is not a block)")
        node = child
    # A whole number is written as YAML would read it, an integer (counts, seeds, degrees),
    # unless it replaces a float: number fields take integers, integer fields refuse 4.0.
    node[path[-1]] = int(value) if isinstance(value, float) and value.is_integer() and \
        not isinstance(node.get(path[-1]), float) else value
