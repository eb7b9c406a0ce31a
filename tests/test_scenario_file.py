"""Scenario files (SPEC §9): the paper's ten runs as files, refusals, and the TOML round trip."""

from __future__ import annotations

import copy
import math
import pathlib

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

import numpy as np
import pytest
from conftest import tree_allclose
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxauv import shipped
from jaxauv.params import NOMINAL_VALUES, PARAM_NAMES
from jaxauv.scenario import (
    PAPER_CONTROLLERS,
    PAPER_EXAMPLES,
    PATH_DEFAULTS,
    Scenario,
    build_scenario,
    paper_config,
)
from jaxauv.scenario_file import (
    dump_config,
    load_config,
    load_scenario,
    save_scenario,
    validate,
)

SCENARIOS = pathlib.Path(__file__).resolve().parents[1] / "jaxauv" / "scenarios"
PAPER_RUNS = [(e, c) for e in PAPER_EXAMPLES for c in PAPER_CONTROLLERS]


# --------------------------------------------------------------------------------------------
# (a) The ten files hold SPEC §8's values


def test_the_ten_paper_files_exist():
    assert sorted(p.name for p in SCENARIOS.glob("*.toml")) == sorted(
        f"{e}_{c}.toml" for e, c in PAPER_RUNS
    )


@pytest.mark.parametrize(("example", "controller"), PAPER_RUNS)
def test_paper_file_holds_paper_config(example, controller):
    loaded = load_config(SCENARIOS / f"{example}_{controller}.toml")
    expected = validate(paper_config(example, controller))
    assert loaded.pop("name") == f"{example}_{controller}"
    assert loaded.pop("description").startswith(f"Example {1 + PAPER_EXAMPLES.index(example)} ")
    expected.pop("name")
    expected.pop("description")
    assert loaded == expected  # exact: the files write floats that read back bit for bit


@pytest.mark.parametrize(("example", "controller"), PAPER_RUNS)
def test_previous_file_holds_the_previous_defaults(example, controller):
    """``previous/<name>`` keeps the run with the gains before the calibration (issue 16)."""
    name = f"{example}_{controller}"
    loaded = load_config(SCENARIOS / "previous" / f"{name}.toml")
    assert load_config(f"previous/{name}") == loaded  # loadable by name too
    expected = validate(paper_config(example, controller, defaults="previous"))
    assert loaded.pop("description").startswith("Previous defaults. Example ")
    expected.pop("description")
    # The files write the gains their controller uses; the others come from DEFAULTS.
    unused = ("kp0", "ki0", "kd0") if controller.startswith("bs") else ("backstepping",)
    for config in (loaded, expected):
        for key in unused:
            config["controller"].pop(key)
    assert loaded == expected


@pytest.mark.parametrize(("example", "controller"), PAPER_RUNS)
def test_paper_file_writes_every_run_value(example, controller):
    """Each file is complete on its own: nothing of the run comes from DEFAULTS silently."""
    raw = tomllib.loads((SCENARIOS / f"{example}_{controller}.toml").read_text())
    for table in ("path", "initial", "guidance", "plant", "disturbance"):
        assert table in raw
    assert set(raw["path"]) == {"kind", *PATH_DEFAULTS[example]}
    assert set(raw["initial"]) == {"position", "attitude", "velocity", "s"}
    assert set(raw["disturbance"]) == {
        "kind",
        "coefficients",
        "window",
        "amplitude",
        "omega",
        "phase",
    }
    assert {"duration", "control_period", "substeps"} <= set(raw)
    ctrl = raw["controller"]
    if ctrl["kind"] == "backstepping":
        assert set(ctrl["backstepping"]) == {"c_theta", "c_psi", "k"}
    else:
        assert {"kp0", "ki0", "kd0"} <= set(ctrl)
    if ctrl["kind"] == "fuzzy_pid":
        assert {"input_scale", "output_scale"} <= set(ctrl) and "fuzzy" in raw


def test_load_scenario_builds_without_simulating():
    scenario = load_scenario(SCENARIOS / "ellipse_fuzzy.toml")
    assert isinstance(scenario, Scenario)
    assert scenario.n_samples == 4000 and scenario.name == "ellipse_fuzzy"
    # 200 s / 0.05 s; the state starts at SPEC §8's (64, 3, 0, 0, 3π/4, 1.5, 0, 0, 0, 0).
    np.testing.assert_array_equal(
        scenario.initial_state, [64.0, 3.0, 0.0, 0.0, 3 * math.pi / 4, 1.5, 0, 0, 0, 0]
    )
    assert tree_allclose(scenario, build_scenario(paper_config("ellipse", "fuzzy")), rtol=0)


def test_validation_keeps_build_scenario_behaviour():
    """Normalising (ints to floats, tuples to lists, parameter tables completed) builds the
    same Scenario as the raw configuration."""
    config = paper_config("tanh", "pid2") | {"duration": 60, "substeps": 2}
    config["plant"] = {"params": {"m11": 1200, "d66": 0.0}}
    config["controller"]["kp0"] = (1, 2, 3)
    assert tree_allclose(build_scenario(validate(config)), build_scenario(config), rtol=0)


def test_file_without_name_is_named_after_the_file(tmp_path):
    path = tmp_path / "my_run.toml"
    path.write_text("duration = 10.0\n")
    assert load_config(path)["name"] == "my_run"


# --------------------------------------------------------------------------------------------
# (b) Refusals: every message names the dotted key and the value given


def _set(config: dict, dotted: str, value) -> dict:
    config = copy.deepcopy(config)
    *tables, last = dotted.split(".")
    node = config
    for t in tables:
        node = node.setdefault(t, {})
    node[last] = value
    return config


BASE = paper_config("tanh", "fuzzy")
NAN, INF = float("nan"), float("inf")

# (dotted key, value, substrings the message must hold)
REFUSALS = [
    # unknown keys, with the closest valid key suggested
    ("durration", 450.0, ["durration", "not a known key", "did you mean 'duration'"]),
    ("controller.kp", [1.0, 1.0, 1.0], ["controller.kp ", "did you mean 'kp0'"]),
    ("controller.Kp0", [1.0, 1.0, 1.0], ["controller.Kp0", "did you mean 'kp0'"]),
    ("controller.backstepping.c_thta", 0.6, ["controller.backstepping.c_thta", "'c_theta'"]),
    ("fuzzy.set", 7, ["fuzzy.set ", "did you mean 'sets'"]),
    ("guidance.delta_x", 10.0, ["guidance.delta_x", "delta_y"]),
    ("controler", {"kind": "pid"}, ["controler", "did you mean 'controller'"]),
    (
        "path.radius",
        60.0,
        ["path.radius", "not a parameter of path kind 'tanh'", "'ellipse', 'helix'", "amplitude"],
    ),
    ("path.amplitud", 50.0, ["path.amplitud", "did you mean 'amplitude'", "path kind 'tanh'"]),
    ("plant.params", {"m111": 1.0}, ["plant.params.m111", "did you mean 'm11'"]),
    ("controller.model", {"w": 1.0}, ["controller.model.w", "did you mean 'W'"]),
    # wrong types
    ("duration", "450", ["duration", "'450' (a string)", "expected a number"]),
    ("guidance.kx", True, ["guidance.kx", "True (a boolean)", "expected a number"]),
    ("controller.kp0", [0.5, "1", 1.0], ["controller.kp0[1]", "'1' (a string)"]),
    ("controller.ki0", 0.005, ["controller.ki0", "0.005", "list of 3 numbers (u, theta, psi)"]),
    ("path", "tanh", ["path", "'tanh' (a string)", "expected a table"]),
    ("controller.backstepping", 0.6, ["controller.backstepping", "0.6", "expected a table"]),
    ("name", 3, ["name", "3", "expected a string"]),
    ("controller.model", 3, ["controller.model", "3", "model name"]),
    # wrong lengths
    (
        "controller.kp0",
        [0.5, 1.0],
        ["controller.kp0 has 2 entries; expected 3 (u, theta, psi)", "[0.5, 1.0]"],
    ),
    ("controller.kd0", [0.1, 1.0, 1.0, 1.0], ["controller.kd0 has 4 entries", "expected 3"]),
    (
        "controller.input_scale",
        [[1.0, 1.0], [1.0, 1.0]],
        ["controller.input_scale has 2 rows", "3 rows (u, theta, psi) of 2 numbers (g_e, g_ec)"],
    ),
    (
        "controller.input_scale",
        [[1.0, 1.0], [1.0, 1.0, 1.0], [1.0, 1.0]],
        ["controller.input_scale[1] has 3 entries", "expected 2 (g_e, g_ec)"],
    ),
    (
        "controller.output_scale",
        [[0.05, 0.05, 0.05], [1.0, 1.0], [1.0, 1.0, 1.0]],
        ["controller.output_scale[1] has 2 entries", "expected 3 (h_p, h_i, h_d)"],
    ),
    (
        "controller.backstepping.k",
        [1000.0, 4000.0, 4000.0, 4000.0],
        ["controller.backstepping.k has 4 entries", "expected 5"],
    ),
    ("initial.position", [-8.0, 2.0], ["initial.position has 2 entries", "expected 3"]),
    ("initial.attitude", [0.0, 0.1, 0.0], ["initial.attitude has 3 entries", "(theta, psi)"]),
    (
        "initial.velocity",
        [1.5, 0.0, 0.0, 0.0],
        ["initial.velocity has 4 entries", "expected 5 (u, v, w, q, r)"],
    ),
    ("disturbance.coefficients", [0.0] * 6, ["disturbance.coefficients has 6 entries", "5"]),
    ("disturbance.window", [160.0], ["disturbance.window has 1 entries", "(t_on, t_off)"]),
    (
        "disturbance.window",
        [350.0, 160.0],
        ["disturbance.window", "[350.0, 160.0]", "t_on <= t_off"],
    ),
    ("path", {"kind": "line", "start": [0.0, 0.0]}, ["path.start has 2 entries", "expected 3"]),
    ("path", {"kind": "line", "direction": [1.0, 0.0, 0.0, 0.0]}, ["path.direction has 4 entries"]),
    (
        "path",
        {"kind": "line", "direction": [0.0, 0.0, -0.0]},
        ["path.direction", "[0.0, 0.0, -0.0]", "non-zero"],
    ),
    # non-finite numbers
    ("controller.kp0", [NAN, 1.0, 1.0], ["controller.kp0[0]", "nan", "finite"]),
    ("duration", INF, ["duration", "inf", "finite"]),
    ("disturbance.omega", -INF, ["disturbance.omega", "-inf", "finite"]),
    ("path.amplitude", NAN, ["path.amplitude", "nan", "finite"]),
    ("plant.params", {"GML": NAN}, ["plant.params.GML", "nan", "finite"]),
    # physically impossible values
    ("plant.params", {"m11": 0.0}, ["plant.params.m11", "0.0", "> 0"]),
    ("controller.model", {"m55": -4061.0}, ["controller.model.m55", "-4061.0", "> 0"]),
    ("plant.params", {"W": 0.0}, ["plant.params.W", "0.0", "> 0"]),
    ("plant.params", {"d22": -1.0}, ["plant.params.d22", "-1.0", ">= 0"]),
    ("control_period", 0.0, ["control_period", "0.0", "> 0"]),
    ("control_period", -0.05, ["control_period", "-0.05", "> 0"]),
    ("duration", 0.0, ["duration", "0.0", "> 0"]),
    ("duration", -450.0, ["duration", "-450.0", "> 0"]),
    (
        "duration",
        450.01,
        ["duration is 450.01 s", "9000.2 control periods", "whole number", "duration = 450.0"],
    ),
    ("control_period", 0.07, ["duration is 450.0 s", "0.07 s", "whole number of samples"]),
    ("substeps", 0, ["substeps", "0", "positive integer"]),
    ("substeps", 1.5, ["substeps", "1.5", "positive integer"]),
    ("substeps", 2.0, ["substeps", "2.0", "positive integer"]),
    ("substeps", True, ["substeps", "True (a boolean)", "positive integer"]),
    ("theta_limit", 0.0, ["theta_limit", "0.0", "> 0"]),
    ("theta_limit", 1.6, ["theta_limit is 1.6", "theta_limit < pi/2"]),
    ("theta_limit", "1.5", ["theta_limit", "'1.5' (a string)", "expected a number"]),
    (
        "initial.attitude",
        [math.pi / 2, 0.0],
        ["initial.attitude[0] (theta)", repr(math.pi / 2), "|theta| < pi/2"],
    ),
    ("initial.attitude", [-2.0, 0.0], ["initial.attitude[0] (theta)", "-2.0", "< pi/2"]),
    ("guidance.speed", 0.0, ["guidance.speed", "0.0", "> 0"]),
    ("guidance.speed", -2.0, ["guidance.speed", "-2.0", "> 0"]),
    ("guidance.delta_y", 0.0, ["guidance.delta_y", "0.0", "> 0"]),
    ("guidance.delta_z", -10.0, ["guidance.delta_z", "-10.0", "> 0"]),
    # unknown kinds and names, the valid ones listed
    ("path.kind", "circle", ["path.kind", "'circle'", "'tanh', 'ellipse', 'line', 'helix'"]),
    ("path.kind", "custom", ["path.kind", "'custom'", "Python function", "CustomPath"]),
    ("controller.kind", "lqr", ["controller.kind", "'lqr'", "'pid', 'fuzzy_pid', 'backstepping'"]),
    ("disturbance.kind", "current", ["disturbance.kind", "'current'", "'none', 'paper'"]),
    ("controller.model", "case3", ["controller.model", "'case3'", "'nominal', 'case1', 'case2'"]),
    ("plant.params", "Nominal", ["plant.params", "'Nominal'", "'nominal'"]),
    # the [fuzzy] extension
    ("fuzzy.family", "trapezoid", ["fuzzy.family", "'trapezoid'", "'triangular', 'gaussian'"]),
    ("fuzzy.sets", 6, ["fuzzy.sets", "6", "5 or 7"]),
    ("fuzzy.sets", 7.0, ["fuzzy.sets", "7.0", "integer 5 or 7"]),
    ("fuzzy.tnorm", "max", ["fuzzy.tnorm", "'max'", "'min', 'product'"]),
    ("fuzzy.defuzz", "mom", ["fuzzy.defuzz", "'mom'", "'centroid', 'exact', 'centre_of_sets'"]),
    ("fuzzy.resolution", 2, ["fuzzy.resolution", "2", "integer >= 3"]),
    ("fuzzy.resolution", 101.0, ["fuzzy.resolution", "101.0", "integer >= 3"]),
]


@pytest.mark.parametrize(
    ("dotted", "value", "expected"), REFUSALS, ids=[f"{d}={v!r}" for d, v, _ in REFUSALS]
)
def test_refusal(dotted, value, expected):
    with pytest.raises(ValueError) as info:
        validate(_set(BASE, dotted, value), source="runs/bad.toml")
    message = str(info.value)
    assert message.startswith("runs/bad.toml: ")
    for part in expected:
        assert part in message, f"{part!r} not in {message!r}"


# The same refusals as a user meets them: from a file, the file named first.
FILE_REFUSALS = [
    (
        "[controller]\nkp0 = [0.5, 1.0]\n",
        ["controller.kp0 has 2 entries; expected 3 (u, theta, psi)"],
    ),
    ("duration = nan\n", ["duration is nan", "finite"]),
    ('[path]\nkind = "custom"\n', ["path.kind", "'custom'", "Python function"]),
    (
        '[controller]\nkind = "fuzzy_pid"\nkp0 = ["0.5", 1, 1]\n',
        ["controller.kp0[0] is '0.5' (a string)"],
    ),
    (
        "[controller.backstepping]\nk = [1, 2, 3, 4, 5]\nc_phi = 0.5\n",
        ["controller.backstepping.c_phi", "did you mean 'c_psi'"],
    ),
    ("[plant.params]\nm33 = -1\n", ["plant.params.m33 is -1.0", "> 0"]),
    ("substeps = 0\n", ["substeps is 0", "positive integer"]),
]


@pytest.mark.parametrize(("text", "expected"), FILE_REFUSALS)
def test_refusal_from_file(tmp_path, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        load_scenario(path)  # refused before anything is built
    assert str(info.value).startswith(f"{path}: ")
    for part in expected:
        assert part in str(info.value)


def test_every_problem_is_reported_at_once():
    config = _set(_set(BASE, "controller.kp0", [1.0]), "guidance.speed", -1.0)
    with pytest.raises(ValueError, match=r"2 problems") as info:
        validate(config, source="x.toml")
    assert "controller.kp0 has 1 entries" in str(info.value)
    assert "guidance.speed is -1.0" in str(info.value)


def test_validate_refuses_a_non_table():
    with pytest.raises(ValueError, match=r"^cfg: the configuration is \[1, 2\]"):
        validate([1, 2], source="cfg")


def test_save_scenario_refuses_before_writing(tmp_path):
    path = tmp_path / "tuned.toml"
    with pytest.raises(ValueError, match="controller.kp0"):
        save_scenario(_set(BASE, "controller.kp0", [1.0, 2.0]), path)
    assert not path.exists()


# --------------------------------------------------------------------------------------------
# (c) Round trip: written, read back and checked, a configuration is unchanged


finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
positive = st.floats(min_value=1e-6, max_value=1e6, allow_nan=False, allow_infinity=False)
number = st.one_of(finite, st.integers(-1000, 1000))
non_negative = st.one_of(st.floats(0.0, 1e6), st.integers(0, 1000))


def vec(n, elements=number):
    return st.lists(elements, min_size=n, max_size=n)


@st.composite
def durations(draw):
    period = draw(
        st.one_of(
            st.sampled_from([0.01, 0.02, 0.05, 0.1]), st.floats(min_value=1e-3, max_value=1.0)
        )
    )
    n = draw(st.integers(1, 20000))
    return {"control_period": period, "duration": n * period}


@st.composite
def paths(draw):
    kind = draw(st.sampled_from(sorted(PATH_DEFAULTS)))
    path = {"kind": kind}
    for key in PATH_DEFAULTS[kind]:
        if draw(st.booleans()):
            if key == "start":
                path[key] = draw(vec(3))
            elif key == "direction":  # the guidance needs a tangent with a horizontal part
                path[key] = draw(
                    vec(3, finite).filter(lambda v: math.hypot(v[0], v[1]) > 1e-6 * abs(v[2]))
                )
            elif kind in ("ellipse", "helix") and key in ("radius", "rate"):
                path[key] = draw(st.sampled_from([-1, 1])) * draw(st.floats(0.01, 1e3))
            elif key in ("depth_amplitude", "climb"):
                path[key] = draw(st.floats(-100.0, 100.0))
            else:
                path[key] = draw(number)
    return path


def parameters():
    masses = {"W", "m11", "m22", "m33", "m55", "m66"}
    table = st.fixed_dictionaries(
        {},
        optional={
            k: positive if k in masses else finite if k == "GML" else st.floats(0.0, 1e4)
            for k in PARAM_NAMES
        },
    )
    return st.one_of(st.sampled_from(["nominal", "case1", "case2"]), table)


def optional_table(**entries):
    return st.fixed_dictionaries({}, optional=entries)


@st.composite
def configs(draw):
    window = sorted(draw(vec(2, st.floats(0.0, 1e4))))
    tables = {
        "path": paths(),
        "initial": optional_table(
            position=vec(3),
            attitude=st.tuples(st.floats(-1.5707963267948963, 1.5707963267948963), finite).map(
                list
            ),
            velocity=vec(5),
            s=number,
        ),
        "guidance": optional_table(
            speed=positive, kx=positive, ky=positive, kz=positive, delta_y=positive,
            delta_z=positive,
        ),
        "controller": optional_table(
            kind=st.sampled_from(["pid", "fuzzy_pid", "backstepping"]),
            model=parameters(),
            kp0=vec(3, non_negative),
            ki0=vec(3, non_negative),
            kd0=vec(3, non_negative),
            input_scale=st.lists(vec(2, non_negative), min_size=3, max_size=3),
            output_scale=st.lists(vec(3, non_negative), min_size=3, max_size=3),
            backstepping=optional_table(c_theta=positive, c_psi=positive, k=vec(5, positive)),
        ),
        "fuzzy": optional_table(
            family=st.sampled_from(["triangular", "gaussian"]),
            sets=st.sampled_from([5, 7]),
            tnorm=st.sampled_from(["min", "product"]),
            defuzz=st.sampled_from(["centroid", "exact", "centre_of_sets"]),
            resolution=st.integers(3, 1001),
        ),
        "plant": optional_table(params=parameters()),
        "disturbance": optional_table(
            kind=st.sampled_from(["none", "paper"]),
            coefficients=vec(5),
            window=st.just(window),
            amplitude=number,
            omega=number,
            phase=number,
        ),
    }
    config = draw(optional_table(name=st.text(max_size=20), substeps=st.integers(1, 8), **tables))
    if draw(st.booleans()):
        config |= draw(durations())
    return config


@settings(max_examples=150, deadline=None)
@given(configs())
def test_dump_validate_round_trip_is_exact(config):
    expected = validate(config)
    # As given (partial) and with every default written out.
    for written in (config, expected):
        text = dump_config(written, header="round trip\nsecond line")
        back = validate(tomllib.loads(text))
        assert back == expected
        # Stricter than ==: the same text again, so -0.0, int/float and order survive too.
        assert dump_config(back) == dump_config(expected)


def test_save_then_load_is_exact_and_accepts_arrays(tmp_path):
    """What the tuning code will do: gains as arrays, saved, loaded back bit for bit."""
    import jax.numpy as jnp

    config = paper_config("ellipse", "fuzzy")
    config["controller"]["kp0"] = jnp.array([0.1 + 0.2, 1.0 / 3.0, 2.0**-40])
    config["controller"]["output_scale"] = np.full((3, 3), 0.1)
    path = tmp_path / "tuned.toml"
    save_scenario(config, path, header="tuned by test")
    assert path.read_text().startswith("# tuned by test\n")
    loaded = load_config(path)
    assert loaded["controller"]["kp0"] == [0.1 + 0.2, 1.0 / 3.0, 2.0**-40]
    assert loaded == validate(config)


def test_dump_escapes_strings_and_quotes_keys():
    config = {"name": 'a "q" \\ \n\t\x00\x7f é', "odd key": {"x.y": [True, False]}}
    assert tomllib.loads(dump_config(config)) == config


def test_dump_refuses_what_toml_cannot_hold():
    with pytest.raises(TypeError, match="name"):
        dump_config({"name": None})


def test_parameter_table_is_completed_from_nominal():
    full = validate({"plant": {"params": {"m11": 1200}}})
    assert full["plant"]["params"] == {**NOMINAL_VALUES, "m11": 1200.0}


# --------------------------------------------------------------------------------------------
# (d) Missing files and TOML syntax errors


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(FileNotFoundError) as info:
        load_scenario(path)
    names = ", ".join(f"{e}_{c}" for e in sorted(PAPER_EXAMPLES) for c in sorted(PAPER_CONTROLLERS))
    assert str(info.value) == (
        f"{path}: no such scenario file, nor a shipped scenario; shipped scenarios: {names}"
    )


def test_missing_file_with_a_shipped_stem_suggests_the_name(tmp_path):
    path = tmp_path / "experiments" / "scenarios" / "ellipse_fuzzy.toml"
    suggestion = "did you mean the shipped scenario 'ellipse_fuzzy'"
    with pytest.raises(FileNotFoundError, match=suggestion):
        load_config(path)


# --------------------------------------------------------------------------------------------
# (e) Shipped scenarios: package data, found by name from any directory


@pytest.mark.parametrize(("example", "controller"), PAPER_RUNS)
def test_shipped_name_loads_the_shipped_file_from_any_directory(
    example, controller, tmp_path, monkeypatch
):
    name = f"{example}_{controller}"
    monkeypatch.chdir(tmp_path)  # no scenario file here
    assert load_config(name) == load_config(SCENARIOS / f"{name}.toml")
    assert shipped.shipped_path(name) == SCENARIOS / f"{name}.toml"


def test_a_file_takes_precedence_over_a_shipped_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    pathlib.Path("ellipse_fuzzy").write_text('name = "mine"\nduration = 1.0\n')
    assert load_config("ellipse_fuzzy")["name"] == "mine"


def test_unknown_name_is_refused_listing_the_shipped_names(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(FileNotFoundError) as info:
        load_scenario("ellipse_fuzy")
    message = str(info.value)
    assert "\n" not in message and message.startswith("ellipse_fuzy: no such scenario file")
    assert all(n in message for n in shipped.shipped_names()) and len(shipped.shipped_names()) == 10


def test_every_shipped_scenario_has_a_one_line_description():
    described = shipped.shipped_descriptions()
    assert list(described) == sorted(f"{e}_{c}" for e, c in PAPER_RUNS)
    for name, text in described.items():
        assert text and "\n" not in text and len(text) <= 100, name


def test_description_must_be_a_string():
    with pytest.raises(ValueError, match=r"^x\.toml: description is 3; expected a string$"):
        validate({"description": 3}, source="x.toml")


def test_toml_syntax_error(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("duration = 450.0\n[controller\nkind = 'pid'\n")
    with pytest.raises(ValueError) as info:
        load_config(path)
    message = str(info.value)
    assert message.startswith(f"{path}: not valid TOML: ")
    assert "line 2" in message and "\n" not in message


def test_directory_and_non_utf8(tmp_path):
    with pytest.raises(ValueError, match="is a directory"):
        load_config(tmp_path)
    path = tmp_path / "latin1.toml"
    path.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    with pytest.raises(ValueError, match=r"latin1\.toml: not UTF-8"):
        load_config(path)
