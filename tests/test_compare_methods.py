"""The tuning study's script (experiments/compare_methods.py): its configurations and their
labels, the gradient's clipping, a continued study's settings, and its flags' refusals. No
tuning runs here; the study itself is run by hand (docs/tuning.md)."""

import json
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import optax
import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "experiments"))
import compare_methods as cm  # noqa: E402

import optimize  # noqa: E402


def _labels(method, **settings):
    return [cm.config_label(c) for c in cm.configurations(method, {**cm.FULL, **settings})]


def test_default_configurations_keep_their_labels():
    """A study from before the clipping and hybrid sweeps resumes: its defaults' labels (the
    run keys) do not change."""
    assert _labels("gradient") == ["lr 0.05, B 8"]
    assert _labels("hybrid") == ["lr 0.05, B 8"]
    assert _labels("snes") == ["pop 8, σ 0.1"]
    assert cm.hybrid_search({"learning_rate": 0.05, "batch": 8}) == (
        {"method": cm.HYBRID["search"], **cm.DF_SETTINGS}, cm.HYBRID["share"])


def test_swept_settings_name_what_is_not_the_default():
    assert _labels("gradient", learning_rates=(0.1,), segments=(0, 400), clips=(1.0, 0.0)) == [
        "lr 0.1, B 8", "lr 0.1, B 8, not clipped", "lr 0.1, B 8, segment 400",
        "lr 0.1, B 8, segment 400, not clipped"]
    configs = cm.configurations("hybrid", {**cm.FULL, "hybrid_searches": ("snes", "cmaes"),
                                           "sigmas": (0.2,), "hybrid_shares": (0.75,)})
    assert [cm.config_label(c) for c in configs] == [
        "lr 0.05, B 8 after snes (pop 8, σ 0.2) for 75%",
        "lr 0.05, B 8 after cmaes (pop 8, σ 0.2) for 75%"]
    assert cm.hybrid_search(configs[0]) == ({"method": "snes", "population": 8, "sigma": 0.2},
                                            0.75)


def _updates(optimizer, grads):
    params = {"x": jnp.zeros(3)}
    state = optimizer.init(params)
    out = []
    for g in grads:
        u, state = optimizer.update({"x": jnp.asarray(g)}, state, params)
        out.append(np.asarray(u["x"]))
    return out


def test_gradient_optimizer_clips_as_configured():
    """The default clip is the default optimizer's; 0 is Adam on the raw gradient; another
    norm changes the steps once a gradient exceeds it."""
    grads = [[10.0, 0.0, 0.0], [-0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]]
    default = _updates(optimize.default_optimizer(0.1), grads)
    same = _updates(cm.gradient_optimizer({"learning_rate": 0.1}), grads)
    unclipped = _updates(cm.gradient_optimizer({"learning_rate": 0.1, "clip": 0.0}), grads)
    adam = _updates(optax.adam(0.1), grads)
    clipped_low = _updates(cm.gradient_optimizer({"learning_rate": 0.1, "clip": 0.05}), grads)
    for a, b in zip(default, same, strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(unclipped, adam, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12)
    assert not np.allclose(unclipped[2], default[2])  # the 10's weight in Adam's moments
    assert not np.allclose(clipped_low[2], default[2])


def test_a_continued_study_takes_defaults_it_did_not_record(tmp_path, monkeypatch):
    """An old record (no defuzzifier, clipping or hybrid settings) is continued with
    tune_paper's defuzzifier and the sweeps' defaults; another defuzzifier is refused."""
    settings = dict(cm.QUICK)
    old = {k: v for k, v in settings.items()
           if k not in ("defuzz", "test_defuzz", "clips", "hybrid_searches", "hybrid_shares")}
    record = {"settings": old, "cpu": cm.cpu_name(), "command": "first", "runs": []}
    (tmp_path / "results.json").write_text(json.dumps(record))
    out = cm.continued(tmp_path, {**settings, "clips": (0.0,)}, "second")
    assert out["settings"]["defuzz"] == cm.tune_paper.DEFUZZ
    assert out["settings"]["clips"] == [cm.CLIP, 0.0]
    assert out["settings"]["hybrid_shares"] == [cm.HYBRID["share"]]
    assert out["command"] == "first; then second"
    with pytest.raises(SystemExit) as err:
        cm.continued(tmp_path, {**settings, "test_defuzz": "exact"}, "third")
    assert err.value.code == 2


@pytest.mark.parametrize("flags, words", [
    (["--hybrid-shares", "1"], "--hybrid-shares"),
    (["--hybrid-searches", "adam"], "--hybrid-searches names 'adam'"),
    (["--defuzz", "mean"], "--defuzz is 'mean'"),
    (["--test-defuzz", "x"], "--test-defuzz is 'x'"),
    (["--clips", "-1"], "--clips"),
])
def test_bad_flags_are_refused_in_one_line(flags, words, monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(sys, "argv", ["compare_methods.py", "--quick", *flags,
                                      "--out", str(tmp_path)])
    with pytest.raises(SystemExit) as err:
        cm.main()
    assert err.value.code == 2
    message = capsys.readouterr().err.strip()
    assert words in message and "\n" not in message, message
