"""Tuning (issue 5): scenario files that carry tuned fuzzy parameters, the target
parameterisation, the tuning objective's gradient, resume, and the tuned scenario file.

Runs are short (10–20 s) and batches tiny, so the whole file stays near a minute on two cores;
the compiled programs are shared between tests through module-level fixtures.
"""

from __future__ import annotations

import numpy as np
import pytest

from jaxauv.fuzzy import paper_rule_indices
from jaxauv.scenario import build_scenario, paper_config
from jaxauv.scenario_file import dump_config, load_scenario, validate

# --------------------------------------------------------------------------------------------
# Scenario files: optional [fuzzy] keys for tuned membership parameters and rules


def _fuzzy_config(**fuzzy):
    config = paper_config("tanh", "fuzzy")
    config["fuzzy"] = fuzzy
    return config


def test_fuzzy_parameter_keys_round_trip_through_a_file(tmp_path):
    centres = [[-0.3, -0.22, -0.1, 0.0, 0.12, 0.25, 0.3], [-1.5, -1.0, -0.5, 0.1, 0.5, 1.0, 1.5]]
    rules = np.eye(7)[np.full((3, 7, 7), 3)]
    rules[1, 2, 4] = [0, 0, 0.25, 0.75, 0, 0, 0]  # a soft consequent
    path = tmp_path / "tuned.toml"
    path.write_text(dump_config(validate(_fuzzy_config(input_centres=centres, rules=rules))))
    system = load_scenario(path).controller.system
    np.testing.assert_array_equal(system.input_centres, centres)
    np.testing.assert_array_equal(system.rules, rules)
    # Keys not given keep the paper's values.
    np.testing.assert_array_equal(system.output_centres[0], np.linspace(0.0, 3.0, 7))
    # Soft rules need the dense engine: a static support would ignore weights off the table.
    assert system.rule_support is None


def test_one_hot_rules_keep_a_rule_support_of_their_own():
    table = paper_rule_indices(7)
    table[2, 0, 0] = 6  # one cell changed from the paper's table
    system = build_scenario(_fuzzy_config(rules=np.eye(7)[table])).controller.system
    assert system.rule_support is not None
    np.testing.assert_array_equal(np.array(system.rule_support), table)


EC_CENTRES = [-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5]


@pytest.mark.parametrize(
    "fuzzy, words",
    [
        (
            {"input_centres": [[-0.3, -0.2, -0.1, 0.0, 0.1, 0.05, 0.3], EC_CENTRES]},
            ["fuzzy.input_centres row e", "strictly ascending"],
        ),
        (
            {"input_centres": [[-0.4, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3], EC_CENTRES]},
            ["fuzzy.input_centres row e", "inside the universe [-0.3, 0.3]"],
        ),
        ({"output_centres": [[0.0, 1.0, 2.0]]}, ["fuzzy.output_centres", "3 rows (dkp, dki, dkd)"]),
        ({"input_widths": [[0.1] * 7] * 2}, ["fuzzy.input_widths", "'gaussian' family"]),
        ({"rules": [[1.0]]}, ["fuzzy.rules has shape (1, 1)", "(3, 7, 7, 7)"]),
        ({"rules": np.full((3, 7, 7, 7), 2.0)}, ["fuzzy.rules", "outside [0, 1]"]),
        ({"rulez": 1}, ["fuzzy.rulez", "did you mean 'rules'"]),
    ],
)
def test_bad_fuzzy_parameters_are_refused_with_the_key(fuzzy, words):
    with pytest.raises(ValueError) as err:
        validate(_fuzzy_config(**fuzzy))
    for word in words:
        assert word in str(err.value), (word, str(err.value))


def test_gaussian_widths_are_accepted_and_must_be_positive():
    widths = [[0.05] * 7, [0.2] * 7]
    full = validate(_fuzzy_config(family="gaussian", input_widths=widths))
    assert full["fuzzy"]["input_widths"] == widths
    with pytest.raises(ValueError, match="expected widths > 0"):
        validate(_fuzzy_config(family="gaussian", input_widths=[[0.05] * 7, [0.0] * 7]))
