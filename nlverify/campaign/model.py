"""The campaign file format: strict pydantic models read through the safe YAML loader.

A campaign lists specs (paths or globs, relative to the campaign file), scenario grids
crossed or zipped over spec parameters and check options, expected verdicts and metric
thresholds per spec or per scenario, the campaign seed, executor settings and the
database and JUnit paths. Errors are located like spec errors: FILE:LINE:COL: field: ...
"""

from __future__ import annotations

import dataclasses
import math
import operator
import re
from collections.abc import Callable
from pathlib import Path as FsPath
from typing import Annotated, Any, Literal

import pydantic
from pydantic import AfterValidator, BeforeValidator, Field, WithJsonSchema

from nlverify.errors import SpecError
from nlverify.spec.load import LoadedDocument, read_input_file, validation_error
from nlverify.spec.models import Count, Name, Seed, Strict
from nlverify.spec.yamlsafe import load_yaml
from nlverify.verdicts import Verdict

AXIS_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$"
Axis = Annotated[str, Field(pattern=AXIS_PATTERN, max_length=130)]
"""A grid axis: an option of a check the entry runs (``montecarlo.samples``), else a
``--set`` name (a parameter ``theta_hat``, ``rate_hz``, ``method``, ``u2.bound``, ...)."""
ExpectKey = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*(:\S.*)?$")]
MAX_POINTS = 10_000
CAMPAIGN_START = "'nlverify: 1' and 'campaign: NAME'"

_OPERATORS: dict[str, Callable[[float, float], bool]] = {
    "<=": operator.le, ">=": operator.ge, "<": operator.lt, ">": operator.gt,
    "==": operator.eq, "!=": operator.ne}
_THRESHOLD = re.compile(r"^\s*(?P<check>[A-Za-z_][A-Za-z0-9_]*)(?::(?P<target>\S+))?"
                        r"\.(?P<metric>[A-Za-z_][A-Za-z0-9_]*)\s*(?P<op><=|>=|==|!=|<|>)\s*"
                        r"(?P<value>[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?)\s*$")


@dataclasses.dataclass(frozen=True)
class Threshold:
    """``CHECK[:TARGET].METRIC OP NUMBER``: every matching result's metric must satisfy it."""

    text: str
    check: str
    target: str | None
    metric: str
    op: str
    value: float

    def holds(self, metric: float) -> bool:
        return _OPERATORS[self.op](metric, self.value)


def parse_threshold(text: str) -> Threshold:
    """Parse a threshold such as ``montecarlo:loop.worst_final_error < 0.05``.

    Raises
    ------
    ValueError
        When the text is not of that form (it is never evaluated as code).
    """
    match = _THRESHOLD.match(text)
    if match is None:
        raise ValueError(f"'{text}' is not a threshold of the form CHECK[:TARGET].METRIC OP "
                         "NUMBER, e.g. 'montecarlo:loop.worst_final_error < 0.05' (OP one "
                         "of < <= > >= == !=)")
    value = float(match["value"])
    if not math.isfinite(value):
        raise ValueError(f"'{text}': the threshold must be a finite number")
    return Threshold(text.strip(), match["check"], match["target"], match["metric"],
                     match["op"], value)


def _threshold_text(value: str) -> str:
    parse_threshold(value)
    return value


ThresholdText = Annotated[str, AfterValidator(_threshold_text)]


def _scalar(value: Any) -> Any:
    if isinstance(value, (dict, list)) or value is None:
        raise ValueError("a grid value is a number, a word or true/false")
    return value


Scalar = Annotated[Any, BeforeValidator(_scalar)]


def _expand_range(value: Any) -> Any:
    """``{start, stop, step}`` (stop included when on the grid) as the list of its values."""
    if not isinstance(value, dict):
        return value
    if set(value) != {"start", "stop", "step"}:
        raise ValueError("a range is written {start: A, stop: B, step: H}, or give the list "
                         "of values")
    try:
        start, stop, step = (float(value[k]) for k in ("start", "stop", "step"))
    except (TypeError, ValueError):
        raise ValueError("start, stop and step of a range are numbers") from None
    if not (step > 0 and stop >= start):
        raise ValueError("a range needs step > 0 and stop >= start")
    count = math.floor((stop - start) / step + 1e-9) + 1
    if count > MAX_POINTS:
        raise ValueError(f"the range has {count} values; at most {MAX_POINTS}")
    # Each value from its index, rounded to the step's decimals: no drift from summing.
    decimals = max(0, -math.floor(math.log10(step)) + 6)
    return [round(start + k * step, decimals) for k in range(count)]


_VALUES_SCHEMA = {"anyOf": [
    {"type": "array", "minItems": 1, "maxItems": MAX_POINTS,
     "items": {"type": ["number", "string", "boolean"]}},
    {"type": "object", "additionalProperties": False, "required": ["start", "stop", "step"],
     "properties": {k: {"type": "number"} for k in ("start", "stop", "step")}}]}
AxisValues = Annotated[list[Scalar], BeforeValidator(_expand_range),
                       Field(min_length=1, max_length=MAX_POINTS),
                       WithJsonSchema(_VALUES_SCHEMA)]
"""An axis's values: a list, or ``{start, stop, step}``."""


class Grid(Strict):
    """Scenario axes: ``cross`` runs every combination, ``zip`` the i-th values together."""

    mode: Literal["cross", "zip"] = "cross"
    axes: dict[Axis, AxisValues] = Field(min_length=1)

    @pydantic.model_validator(mode="after")
    def _sizes(self) -> Grid:
        lengths = {len(v) for v in self.axes.values()}
        if self.mode == "zip" and len(lengths) > 1:
            raise ValueError(f"mode zip needs axes of equal length, got "
                             f"{', '.join(f'{k}: {len(v)}' for k, v in self.axes.items())}")
        if self.mode == "cross" and math.prod(len(v) for v in self.axes.values()) > MAX_POINTS:
            raise ValueError(f"the grid has more than {MAX_POINTS} points")
        return self


class ScenarioExpect(Strict):
    """Expectations of the scenarios whose grid values match ``when`` (of the spec named
    ``spec`` only, when the entry's path is a glob of several)."""

    when: dict[Axis, Scalar] = Field(min_length=1)
    spec: str | None = None
    expect: dict[ExpectKey, Verdict] = {}
    metrics: list[ThresholdText] = []


class Entry(Strict):
    """Specs (a path or a glob, relative to the campaign file) and how to run them."""

    path: str = Field(min_length=1)
    checks: list[Name] | None = None  # a subset of the spec's checks; default all
    options: dict[Name, dict[str, Any]] = {}  # per check, merged over the spec's options
    grid: Grid | None = None
    expect: dict[ExpectKey, Verdict] | None = None  # default: the spec's own expect
    metrics: list[ThresholdText] = []
    scenarios: list[ScenarioExpect] = []
    chunk: Count | None = None  # montecarlo random cases per unit; default: one unit
    # fail: a result without an expectation must pass (proved or no_counterexample);
    # report: it is shown, not judged (a sensitivity grid with expectations at known points)
    unexpected: Literal["fail", "report"] = "fail"


class Executor(Strict):
    """Where units run: ``local`` process pool, ``dask`` cluster or ``serial`` in-process."""

    kind: Literal["local", "dask", "serial"] = "local"
    workers: Count | None = None  # default: the CPU count (local) or a LocalCluster's
    scheduler: str | None = None  # dask scheduler address; default: a LocalCluster


class Campaign(Strict):
    """A whole campaign file (format version 1)."""

    nlverify: Literal[1] = Field(description="format version; always 1")
    campaign: Annotated[str, Field(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*$", max_length=80)]
    title: str = ""
    description: str = ""
    seed: Seed = 0
    specs: list[Entry] = Field(min_length=1)
    executor: Executor = Executor()
    db: str | None = None  # relative to the working directory, like --db
    junit: str | None = None


@dataclasses.dataclass(frozen=True)
class LoadedCampaign(LoadedDocument):
    """A validated campaign with its text, content hash and line marks."""

    campaign: Campaign

    @property
    def folder(self) -> FsPath:
        return FsPath(self.file).parent


def load_campaign_file(path: str | FsPath) -> LoadedCampaign:
    """Read and validate a campaign file.

    Raises
    ------
    SpecError
        With the file, line, column and field of the first problem.
    """
    file = str(path)
    data = read_input_file(path, "campaign")
    tree, marks = load_yaml(data, file, kind="campaign file", starts=CAMPAIGN_START)
    if tree.get("nlverify") != 1 or "campaign" not in tree:
        line = marks.get(("nlverify",), (1, 1))[0]
        raise SpecError(f"not a campaign file: it starts with {CAMPAIGN_START}", file=file,
                        line=line,
                        field="campaign" if tree.get("nlverify") == 1 else "nlverify")
    try:
        campaign = Campaign.model_validate(tree)
    except pydantic.ValidationError as exc:
        raise validation_error(exc, tree, marks, file, model=Campaign) from None
    return LoadedCampaign(data.decode("utf-8"), file, marks, campaign)


def campaign_schema() -> dict[str, Any]:
    """The JSON Schema of the campaign format (``nlverify schema campaign``)."""
    data = Campaign.model_json_schema()
    data["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    data["title"] = "nlverify campaign, format 1"
    return data
