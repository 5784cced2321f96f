"""Row-wise inference: the fast actor path gives model.predict's bits, row by row, for every shipped model."""

from __future__ import annotations

import numpy as np
import pytest

from agents.inference import actor_chain, predict_rows
from agents.model_folder import load_trained
from agents.shipped_agents import MODELS_DIR

MODELS = sorted(p.name for p in MODELS_DIR.iterdir() if (p / "model.zip").is_file())


def predict_each(model, obs):
    return np.concatenate([model.predict(obs[i:i + 1], deterministic=True)[0] for i in range(obs.shape[0])])


@pytest.mark.parametrize("name", [pytest.param(n, marks=() if n == "nominal" else pytest.mark.slow) for n in MODELS])
def test_rows_are_predicts_bits(name):
    model, _, _ = load_trained(MODELS_DIR / name)
    rng = np.random.default_rng(0)
    # normalised observations, some far out so the clip to the action space bites
    obs = rng.normal(0.0, 3.0, (40, *model.observation_space.shape))
    actions, state = predict_rows(model, obs)
    expected = predict_each(model, obs)
    assert actions.dtype == expected.dtype and actions.shape == expected.shape
    assert np.array_equal(actions, expected)
    assert np.all(actions >= model.action_space.low) and np.all(actions <= model.action_space.high)
    if actor_chain(model) is not None:
        assert state is None
        # one row's action does not depend on the rows beside it
        assert np.array_equal(predict_rows(model, obs[3:4])[0], actions[3:4])


def test_recurrent_models_keep_predict():
    recurrent = [n for n in MODELS if n.endswith("-recurrent")]
    assert recurrent, "a recurrent model ships"
    model, _, _ = load_trained(MODELS_DIR / recurrent[0])
    assert actor_chain(model) is None  # an LSTM carries state: model.predict, row by row
    assert actor_chain(load_trained(MODELS_DIR / "nominal")[0]) is not None


def test_a_rows_action_does_not_depend_on_where_it_sits_in_the_batch():
    """A linear actor's 3 outputs moved in the last bit with the row's offset (its memory alignment)."""
    linear = [n for n in MODELS if n.endswith("-es")]
    assert linear, "a linear (es-residual) model ships"
    model, _, _ = load_trained(MODELS_DIR / linear[0])
    row = np.random.default_rng(1).normal(0.0, 1.0, (1, *model.observation_space.shape))
    alone = predict_rows(model, row)[0][0]
    for offset in range(16):
        batch = np.zeros((16, *model.observation_space.shape))
        batch[offset] = row[0]
        assert np.array_equal(predict_rows(model, batch)[0][offset], alone), offset
