"""Typed evidence: what a check's verdict rests on, one small model per kind.

Every kind is a frozen pydantic model with a ``kind`` tag; :meth:`Evidence.to_json` gives
the JSON that is stored (the store's ``check_results.evidence`` column) and
:meth:`Evidence.from_json` reads it back into the right class, so that readers (render,
replay, rank, reports) use attributes instead of decoding dicts by string key. The stored
JSON of each kind is documented in docs/evidence.md.

Numbers follow the project's one JSON convention (:func:`json_number`):
NaN is ``null``, ±inf is ``"inf"``/``"-inf"``. Free-form parts (a stored case, the
options a search ran with) are normalized to that JSON when the evidence is made, so that
``from_json(e.to_json()) == e``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, BeforeValidator, ConfigDict, PlainSerializer, field_serializer


def json_number(value: Any) -> Any:
    """A number as stored and printed: NaN is null, ±inf is "inf"/"-inf" (JSON has neither)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return value


def decode_number(value: Any) -> Any:
    """The inverse of :func:`json_number` for a field that holds a float."""
    if value is None:
        return math.nan
    if value in ("inf", "-inf"):
        return float(value)
    return value


def jsonable(value: Any) -> Any:
    """``value`` as plain JSON data in the project's convention (numpy scalars and arrays
    become Python numbers and lists; tuples lists; non-finite floats as in json_number)."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, bool | str) or value is None:
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return json_number(value)
    import numpy as np

    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return json_number(float(value))
    if isinstance(value, BaseModel):
        return jsonable(value.model_dump(mode="python"))
    raise TypeError(f"not JSON data: {type(value).__name__}")


#: A float field: NaN and ±inf stored the project's way, read back exactly.
Number = Annotated[float, BeforeValidator(decode_number),
                   PlainSerializer(json_number, return_type=Any)]
#: Free-form JSON data (normalized when the evidence is made).
JSONData = Annotated[Any, BeforeValidator(jsonable)]
JSONDict = Annotated[dict[str, Any], BeforeValidator(jsonable)]


class Evidence(BaseModel):
    """Base of every evidence kind."""

    model_config = ConfigDict(frozen=True, extra="forbid", defer_build=True)
    kind: str

    def to_json(self) -> dict[str, Any]:
        """The stored JSON of this evidence (``kind`` first)."""
        return dict(self.model_dump(mode="json"))

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Evidence:
        """The evidence object that :meth:`to_json` stored, of the class its ``kind`` names.

        Raises
        ------
        ValueError
            When ``kind`` is missing or names no registered kind.
        """
        kind = data.get("kind")
        if kind not in EVIDENCE_KINDS:
            raise ValueError(f"unknown evidence kind {kind!r} (known: "
                             f"{', '.join(sorted(EVIDENCE_KINDS))})")
        return EVIDENCE_KINDS[kind].model_validate(dict(data))

    def stored_cases(self) -> list[KeptCase]:
        """The replayable cases this evidence stores (none for most kinds)."""
        return []


EVIDENCE_KINDS: dict[str, type[Evidence]] = {}
EV = TypeVar("EV", bound=Evidence)


def evidence_kind(cls: type[EV]) -> type[EV]:
    """Register an evidence class under the default of its ``kind`` field."""
    kind = cls.model_fields["kind"].default
    if not isinstance(kind, str) or kind in EVIDENCE_KINDS:
        raise ValueError(f"{cls.__name__}: kind {kind!r} is not a new string tag")
    EVIDENCE_KINDS[kind] = cls
    return cls


class GrowthTableData(BaseModel):
    """ω(δ, R): ``omega[i][j]`` for ``deltas[i]`` and ``radii[j]`` (null where values
    overflowed); ``exponents[i]`` the fitted growth exponent p of row i."""

    model_config = ConfigDict(frozen=True, extra="forbid", defer_build=True)
    radii: list[float]
    deltas: list[float]
    omega: list[list[float | None]]
    exponents: list[float | None]
    evaluations: int | None = None  # algebraic maps: function evaluations
    non_finite: int | None = None
    # dynamic maps (paired simulations)
    omega_half_horizon: list[list[float | None]] | None = None
    horizon: float | None = None
    trajectories: int | None = None
    steps: int | None = None
    extended: JSONDict | None = None


@evidence_kind
class GrowthEvidence(Evidence):
    """Incremental stability of one map: the ω(δ, R) table, the witness (u, v) of the
    largest deviation, the sympy analysis, and for a linear block its matrices and gain."""

    kind: Literal["growth"] = "growth"
    inputs: list[str]
    method: str = "sampling"  # or "paired RK4 simulations"
    table: GrowthTableData | None = None
    symbolic: JSONDict | None = None
    witness: JSONDict | None = None
    reason: str | None = None
    sampled_parameters: str | None = None
    fixed: dict[str, str] | None = None
    certificate_rechecked: bool | None = None
    linear: JSONDict | None = None
    simulated: str | None = None
    note: str | None = None


@evidence_kind
class UnimodularEvidence(Evidence):
    """Unimodularity of M: singularities found, residual re-checks, a witness."""

    kind: Literal["unimodular"] = "unimodular"
    singularities: list[str] = []
    rechecked: int = 0
    rechecked_digits: int = 50
    reason: str | None = None
    witness: list[float] | None = None
    symbolic_inverse: bool | None = None


@evidence_kind
class TheoryEvidence(Evidence):
    """The Lemma 10 / Theorem 13 / Fact 12 reasoning of an undo design."""

    kind: Literal["theory"] = "theory"
    M: str
    F: str
    loop: JSONDict
    warnings: list[str] = []
    reasoning: str
    unimodular: str | None = None


@evidence_kind
class LoopEvidence(Evidence):
    """The assembled closed loop: its states, disturbance signals and controller form."""

    kind: Literal["loop"] = "loop"
    states: list[str]
    disturbances: list[str]
    controller: str
    poles_not_computed: str = ""  # why the loop has no pole verdict (a nonlinear loop)


@evidence_kind
class PolesEvidence(Evidence):
    """Closed-loop poles as [real, imaginary] pairs: s-plane (``domain`` continuous) or
    z-plane (discrete: a sampled loop at ``rate_hz`` with the controller's ``method``), and
    the exact test that decided the verdict."""

    kind: Literal["poles"] = "poles"
    poles: list[list[float]]
    domain: Literal["continuous", "discrete"] = "continuous"
    test: str = ""
    rate_hz: Number | None = None
    method: str | None = None


@evidence_kind
class InverseEvidence(Evidence):
    """The M(M⁻¹(z)) = z test: the worst sample ``z`` (None when every sample passed)."""

    kind: Literal["inverse"] = "inverse"
    z: list[float] | None = None


class KeptSignal(BaseModel):
    """The disturbance of a kept case: its family's parameters (as ``replay`` reads them;
    a replayed batch also records its channel count)."""

    model_config = ConfigDict(frozen=True, extra="allow", defer_build=True)
    params: JSONDict


class KeptMetrics(BaseModel):
    """The re-simulated metrics of a kept case, what ``replay`` must reproduce bit for bit
    (NaN where a metric does not apply: no escape, no tracking window); a case stored by
    an earlier version has fewer of them."""

    model_config = ConfigDict(frozen=True, extra="allow", defer_build=True)
    sup_state: Number = math.nan
    final_error: Number = math.nan
    sup_error: Number = math.nan
    escape_time: Number = math.nan
    window_error: Number = math.nan
    left_domain: Number = math.nan

    def stored(self) -> dict[str, Any]:
        """The metrics as stored (JSON numbers), only those the case was stored with."""
        return dict(self.model_dump(mode="json", exclude_unset=True))


class KeptCase(BaseModel):
    """A case a search kept, as stored: how it was drawn (``stage``, ``family``, ``seed``,
    ``index``), its signal and initial state, how it was judged (``kind``, ``reason``,
    ``margin``, ``growth_rate``; ``horizon``: the extended run its metrics are
    re-simulated to, when it was judged on one) and the metrics ``replay`` reproduces.

    Stored with exactly the fields it was made with (:meth:`record`), so that a case of an
    earlier version reads and writes back unchanged."""

    model_config = ConfigDict(frozen=True, extra="allow", defer_build=True)
    stage: str
    family: str
    index: int
    x0: list[float]
    disturbance: KeptSignal
    kind: str = ""
    reason: str = ""
    seed: int | None = None
    margin: Number = math.nan
    growth_rate: Number = math.nan
    horizon: float | None = None
    metrics: KeptMetrics = KeptMetrics()

    def record(self) -> dict[str, Any]:
        """The case as stored JSON (the fields it was made with)."""
        return dict(self.model_dump(mode="json", exclude_unset=True))


class CaseEvidence(Evidence):
    """Evidence that stores replayable cases with the options and overrides they ran with."""

    cases: list[KeptCase] = []
    options: JSONDict = {}
    overrides: JSONDict = {}
    settings: JSONDict = {}

    @field_serializer("cases")
    def _cases_as_made(self, cases: list[KeptCase]) -> list[dict[str, Any]]:
        return [c.record() for c in cases]

    def stored_cases(self) -> list[KeptCase]:
        return list(self.cases)


@evidence_kind
class SearchEvidence(CaseEvidence):
    """A Monte Carlo and adversarial search: what it tried, what failed, the worst cases
    (worst first), the classification criterion."""

    kind: Literal["search"] = "search"
    tried: dict[str, int]
    failures: dict[str, int]
    families: dict[str, int]
    optimizer: JSONDict = {}
    channels: list[str] = []
    criterion: str = ""
    index_range: list[int] | None = None  # the chunk of random cases (None: all)


@evidence_kind
class BisectionEvidence(CaseEvidence):
    """The smallest falsifying amplitude of one channel in one direction."""

    kind: Literal["bisection"] = "bisection"
    bisect: JSONDict


class SweepPoint(BaseModel):
    """One grid value of a sweep and the verdict of the search there."""

    model_config = ConfigDict(frozen=True, extra="forbid", defer_build=True)
    value: float
    verdict: str
    summary: str


@evidence_kind
class SweepEvidence(Evidence):
    """A parameter swept over a grid: the verdict at each point and the robustness found,
    reading the grid as written, from the nominal design outward (``passing``: the last
    value of the passing run from the first grid value; ``intervals``: every run of
    consecutive passing points, as [first, last])."""

    kind: Literal["sweep"] = "sweep"
    parameter: str
    points: list[SweepPoint]
    passing: Number | None = None
    first_failing: Number | None = None
    downward: bool = False  # the grid is written decreasing (e.g. a sampling rate)
    intervals: list[list[Number]] = []


@evidence_kind
class StiffnessEvidence(Evidence):
    """A loop too stiff for the engine's fixed step: its fastest mode."""

    kind: Literal["stiffness"] = "stiffness"
    eigenvalue: list[float]


@evidence_kind
class CertificateEvidence(Evidence):
    """A Lyapunov-type certificate: V, its matrices, the certified set and how it was
    re-verified (``lyapunov`` check; fields in docs/evidence.md)."""

    kind: Literal["certificate"] = "certificate"
    method: str
    states: list[str]
    V: str = ""
    P: list[list[float]] | None = None
    center: list[float] = []
    level: Number | None = None
    region: dict[str, list[float]] = {}
    rate: Number | None = None
    margins: dict[str, Number] = {}
    bounds: dict[str, Number] = {}
    solver: str = ""
    status: str = ""
    solve_time_s: Number | None = None
    rechecked: JSONDict = {}
    samples: list[list[float]] = []


@evidence_kind
class NoteEvidence(Evidence):
    """Evidence that is only words (and, for results migrated from schema 1, the data
    they stored)."""

    kind: Literal["note"] = "note"
    reason: str = ""
    details: JSONDict = {}


@evidence_kind
class NotSoughtEvidence(Evidence):
    """A certificate sought by default that does not apply to the loop, listed with the
    reason; its result does not count toward any verdict (docs/verdicts.md §2)."""

    kind: Literal["not_sought"] = "not_sought"
    reason: str = ""


NO_EVIDENCE = NoteEvidence()


class LambdaIteration(BaseModel):
    """One iterate of the λ program's convex–concave procedure (the first is the start)."""

    model_config = ConfigDict(frozen=True, extra="forbid", defer_build=True)
    lam: list[float]
    objective: Number
    status: str
    accepted: bool
    solve_time_s: Number


class LambdaCheckpoint(BaseModel):
    """‖η₁‖_t against γ‖η₂(λ*)‖_t and the largest γ‖η₂(λ)‖_t any admissible λ reaches."""

    model_config = ConfigDict(frozen=True, extra="forbid", defer_build=True)
    t: Number
    eta1_norm: Number
    gamma_eta2_norm: Number
    reachable: Number
    satisfied: bool


@evidence_kind
class LambdaProgramEvidence(Evidence):
    """The λ program (``lambda`` check): λ*, the small-gain margin, the iterations and the
    tracking errors (docs/lambda-program.md).

    ``status``: solved, infeasible (``failing_checkpoint`` is the time no admissible λ
    satisfies), data_diverged (the spec's plant diverges under C0), no_start or
    solver_failed. Errors are ‖r − ŷ‖₂ on [0, horizon]; ``measured_*`` are None where the
    loop was not re-simulated (λ* = 0 or no solution), ``predicted_*`` where no program
    was solved.
    """

    kind: Literal["lambda_program"] = "lambda_program"
    status: str
    reason: str
    gamma: Number
    budget: Number
    lam: list[float]
    small_gain: Number  # γ ‖λ*‖₁
    small_gain_certified: Number  # γ Σ |λᵢ| ‖Q_ci‖∞ with the certified upper bounds
    basis_norms: list[float]  # certified upper bounds of ‖Q_ci‖∞
    bezout_residual: Number
    iterations: list[LambdaIteration]
    checkpoints: list[LambdaCheckpoint]
    failing_checkpoint: Number | None
    horizon: Number
    predicted_error_c0: Number | None
    predicted_error: Number | None
    measured_error_c0: Number | None
    measured_error: Number | None
    measured_escape_time: Number | None
    nominal_stable: bool  # C(λ*) stabilizes P0 (its closed-loop poles, recomputed)
    controller: dict[str, list[float]]  # C(λ*) as num/den
    data: str  # "simulation" or the CSV file
    filtering: str
    simulation: str
    solve_time_s: Number


@evidence_kind
class HarmonicsEvidence(Evidence):
    """The steady-state harmonics of y and e = r − y (``harmonics`` check): dB per
    harmonic of the design and of its baseline, the window and the disturbance that drove
    the loop (docs/harmonics.md)."""

    kind: Literal["harmonics"] = "harmonics"
    reason: str = ""
    fundamental_hz: Number = 0.0
    harmonics: list[int] = []
    y_db: list[float] = []
    e_db: list[float] = []
    baseline: dict[str, float | str] = {}
    baseline_y_db: list[float] = []
    baseline_e_db: list[float] = []
    settle: Number = 0.0
    periods: int = 0
    step: Number = 0.0
    aligned: bool = True
    disturbance: JSONDict = {}
