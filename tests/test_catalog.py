"""The shipped catalog says what docs/catalog.md says, and specs/README.md's examples work.

Every ```yaml block of specs/README.md is merged into a catalog spec (a top-level block
replaces those keys, an indented block replaces keys of the plant) and must pass
`nlverify validate` for at least one of them.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from nlverify.spec.yamlsafe import load_yaml
from tests.conftest import SPECS

README = SPECS / "README.md"
APPENDIX_A = ("appendixA-state-x", "appendixA-observer-x", "appendixA-observer-xi",
              "appendixA-model-follower", "appendixC-discrete-model-follower")
BASES = ("example11", "example15", "example1-nmp", "example2-observer-cubic",
         "sec233-nonlinear-damping", "appendixA-model-follower")


def data(name: str) -> dict[str, Any]:
    tree, _ = load_yaml((SPECS / f"{name}.yaml").read_bytes(), f"{name}.yaml")
    return tree


def readme_blocks() -> list[str]:
    return re.findall(r"```yaml\n(.*?)```", README.read_text(encoding="utf-8"), re.S)


def _merge(base: dict[str, Any], block: str) -> dict[str, Any]:
    merged = copy.deepcopy(base)
    if block.startswith("  "):
        merged["plant"].update(yaml.safe_load("plant:\n" + block)["plant"])
        return merged
    fragment = yaml.safe_load(block)
    if "nlverify" in fragment:
        return fragment
    for key, value in fragment.items():
        if key == "parameters":
            merged.setdefault("parameters", {}).update(value)
        else:
            merged[key] = value
    return merged


def test_readme_has_an_example_for_every_construct() -> None:
    text = "\n".join(readme_blocks())
    for construct in ("class: L", "M: identity", "map:", "inverse:", "tf:", "zpk:", "ss:",
                      "states:", "parameters:", "functions:", "args:", "diff(", "gain:",
                      "ode:", "undo:", "state_feedback:", "observer:", "coordinates: xi",
                      "model_follower:", "adaptive:", "sampling:", "bound:", "initial_bound:",
                      "reference:", "expr:", "checks:", "expect:", "seed:",
                      "lambda_program:", "simulate:"):
        assert construct in text, construct
    assert "nlverify schema" in README.read_text(encoding="utf-8")


@pytest.mark.parametrize("index", range(len(readme_blocks())))
def test_readme_example_validates(run_cli, tmp_path: Path, index: int) -> None:
    block = readme_blocks()[index]
    errors = []
    for name in BASES:
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(_merge(data(name), block), sort_keys=False),
                        encoding="utf-8")
        code, _, err = run_cli("validate", str(path))
        if code == 0:
            return
        errors.append(err.strip())
    pytest.fail(f"README block {index} validates with no catalog spec:\n{block}\n" +
                "\n".join(errors))


@pytest.mark.parametrize("path", sorted(SPECS.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_spec_has_title_source_description_and_its_file_name(path: Path) -> None:
    spec = data(path.stem)
    assert spec["name"] == path.stem
    assert spec["title"] and spec["description"]
    assert re.search(r"Appendix [ABC]|Section 2\.\d", spec["source"]), spec["source"]
    assert "expected (docs/catalog.md)" in path.read_text(encoding="utf-8") or "expect" in spec


@pytest.mark.parametrize("name", APPENDIX_A)
def test_appendix_a_specs_share_the_benchmark_and_estimate_theta_hat(name: str) -> None:
    spec = data(name)
    plant = spec["plant"]
    assert plant["dynamics"] == {"x1": "x2 + theta*f(x1)", "x2": "x3", "x3": "u"}
    assert plant["functions"] == {"f": "-s**2"} and plant["parameters"] == {"theta": 1.0}
    assert plant["outputs"] == {"y": "x1"} and set(plant["states"].values()) == {0}
    assert "theta_hat" in spec["parameters"]
    (form, body), = ((k, v) for k, v in spec["controller"].items() if k != "sampling")
    assert body["estimate"] == {"theta": "theta_hat"}
    assert body["C"] == {"tf": {"num": [70.2223, 40.0553, 10],
                                "den": [1, 9.5219, 35.3333, 66.6297]}}
    if form == "observer":
        # L = (18, 107, 210): A - L c^T of the chain has the poles -5, -6, -7.
        L = np.array(body["L"], dtype=float)
        A = np.diag([1.0, 1.0], 1) - np.outer(L, [1, 0, 0])
        np.testing.assert_allclose(np.sort(np.linalg.eigvals(A).real), [-7, -6, -5],
                                   atol=1e-9)
    assert spec["reference"] == {"step": 1.0}


def test_appendix_c_is_the_model_follower_plus_400_hz_rk4() -> None:
    cont, disc = data("appendixA-model-follower"), data("appendixC-discrete-model-follower")
    controller = dict(disc["controller"])
    assert controller.pop("sampling") == {"rate_hz": 400, "method": "rk4"}
    assert controller == cont["controller"]
    assert disc["plant"] == cont["plant"] and disc["parameters"] == cont["parameters"]


def test_sec233_bounds_imply_the_reports_alpha_conditions() -> None:
    spec = data("sec233-nonlinear-damping")
    b1 = spec["disturbances"]["d1"]["bound"]
    b2 = spec["disturbances"]["d2"]["bound"]
    a1, a2 = spec["parameters"]["alpha1"], spec["parameters"]["alpha2"]
    # sup over the box of |d1^2 + d2| is b1^2 + b2, of 2|d1| is 2 b1.
    assert b1**2 + b2 <= a1 and 2 * b1 <= a2
    assert spec["parameters"]["delta"] == 1


def test_example2_models_d_as_a_generated_sensor_error() -> None:
    spec = data("example2-observer-cubic")
    assert spec["disturbances"] == {"u2": {"dynamics": "-u2", "initial_bound": 10.0}}
    assert {"alpha", "beta"} <= set(spec["parameters"])


def test_example14_is_example11_with_the_cubic_c_p() -> None:
    e11, e14 = data("example11"), data("example14")
    assert e14["plant"] == e11["plant"]
    assert e14["controller"] == {"undo": {"C_P": {"map": ["e + e**3"]}}}
