"""The ridge probes of vtrl.probes: the closed form against an independent least-squares solve, the protocol on
features that do and do not carry the hidden variable, and the table computed from the per-feature files."""

import json

import numpy as np
import pytest
import torch
from gymnasium import spaces

from vtrl.data.counterfactual import BEFORE_CONTACT, Replay
from vtrl.probes import (ProbeRows, bin_index, bin_labels, choose_alpha, load_probes, probe_feature, ridge_predict,
                         summarize_probes, write_probe_report)

SEQUENCES, REPLAYS, STEPS = 6, 4, 16
TEST = [4, 5]


def test_ridge_matches_an_independent_least_squares_solve():
    rng = np.random.default_rng(0)
    for n, d in ((60, 8), (20, 45)):  # more rows than features, and fewer
        x = rng.normal(size=(n, d)) * rng.uniform(0.01, 10.0, size=d) + rng.normal(size=d)
        y = x @ rng.normal(size=d) + rng.normal(size=n)
        alpha = 3.0
        a = (x - x.mean(0)) / x.std(0)  # standardised, as the probe does
        augmented = np.vstack([a, np.sqrt(alpha) * np.eye(d)])  # |A w - y|^2 + alpha |w|^2 as least squares
        w = np.linalg.lstsq(augmented, np.concatenate([y - y.mean(), np.zeros(d)]), rcond=None)[0]
        x_new = rng.normal(size=(d + 7, d))  # more points than features: the predictions pin down w
        expected = ((x_new - x.mean(0)) / x.std(0)) @ w + y.mean()
        found = ridge_predict(torch.from_numpy(x), torch.from_numpy(y)[:, None], [0.5, alpha], torch.from_numpy(x_new))
        assert found.shape == (2, d + 7, 1)
        np.testing.assert_allclose(found[1, :, 0].numpy(), expected, rtol=1e-8, atol=1e-10)
        assert not np.allclose(found[0, :, 0].numpy(), expected)  # another alpha, another map


def test_bins_of_steps_since_contact():
    assert bin_labels((0, 5, 10, 20)) == ["before contact", "0-4", "5-9", "10-19", "20+"]
    since = torch.tensor([BEFORE_CONTACT, 0, 4, 5, 9, 10, 19, 20, 100])
    assert bin_index(since, (0, 5, 10, 20)).tolist() == [0, 1, 1, 2, 2, 3, 3, 4, 4]
    with pytest.raises(ValueError, match="starting at 0"):
        bin_labels((1, 5))


def _rows(seed: int = 0) -> tuple[ProbeRows, spaces.Dict]:
    """Replays of 6 sequences x 4 draws, 16 steps each, first contact at step 4: ``h`` continuous, ``k`` discrete."""
    space = spaces.Dict({"h": spaces.Box(-1.0, 1.0, shape=(), dtype=np.float64), "k": spaces.Discrete(3)})
    space.seed(seed)
    since = np.maximum(np.arange(STEPS) - 4, BEFORE_CONTACT)
    replays = [Replay(i, 100 + i, j, {k: v.item() for k, v in space.sample().items()}, {}, since)
               for i in range(SEQUENCES) for j in range(REPLAYS)]
    return ProbeRows.of(replays), space


def _features(rows: ProbeRows, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    n = len(rows.episode)
    h, k = rows.target("h"), rows.target("k")
    nuisance = torch.randn(n, 5, generator=g, dtype=torch.float64) * 10  # (N, 5)
    one_hot = torch.nn.functional.one_hot(k.long(), 3).double()  # (N, 3)
    signal = torch.cat([h[:, None] + 0.01 * torch.randn(n, 1, generator=g, dtype=torch.float64), one_hot, nuisance], 1)
    return {"signal": signal, "noise": torch.randn(n, 12, generator=g, dtype=torch.float64)}


def test_a_feature_that_is_the_hidden_variable_scores_one_and_noise_scores_at_most_zero():
    rows, space = _rows()
    features = _features(rows)
    signal = probe_feature("signal", features["signal"], rows, space, TEST)
    noise = probe_feature("noise", features["noise"], rows, space, TEST)
    held = {e["episode"] for e in rows.episodes if e["sequence"] in TEST}
    for name in ("h", "k"):
        assert list(signal["hidden"][name]["bins"]) == bin_labels()[:4]  # no step 20 steps after contact
        for label, b in signal["hidden"][name]["bins"].items():
            assert {e["episode"] for e in b["episodes"]} == held  # scored on every held-out episode only
            assert all(e["score"] > 0.99 for e in b["episodes"]), (name, label)
            assert b["train_episodes"] == (SEQUENCES - len(TEST)) * REPLAYS
    for label, b in noise["hidden"]["h"]["bins"].items():
        assert np.mean([e["score"] for e in b["episodes"]]) < 0.1, label
    for label, b in noise["hidden"]["k"]["bins"].items():
        assert np.mean([e["score"] for e in b["episodes"]]) < 0.75, label  # chance: 1/3
    # The continuous score is 1 - MSE / Var, Var of the uniform draw over [-1, 1].
    e = signal["hidden"]["h"]["bins"]["0-4"]["episodes"][0]
    assert signal["hidden"]["h"]["variance"] == pytest.approx(4 / 12) and e["score"] == pytest.approx(1 - e["mse"] * 3)


def test_cross_validation_prefers_little_shrinkage_for_a_signal_and_much_for_noise():
    rows, space = _rows()
    features = _features(rows)
    train = ~torch.isin(rows.sequence, torch.tensor(TEST))
    y, episode, groups = rows.target("h")[train], rows.episode[train], rows.sequence[train]
    small = choose_alpha(features["signal"][train], y, episode, groups, "continuous", 1 / 3, space["h"])
    large = choose_alpha(features["noise"][train], y, episode, groups, "continuous", 1 / 3, space["h"])
    assert small <= 1.0 and large >= 100.0


def test_the_table_is_computed_from_the_probe_files(tmp_path):
    rows, space = _rows()
    files = []
    for name, x in _features(rows).items():
        record = {"task": "Toy", "settings": {"seed": 0}, **probe_feature(name, x, rows, space, TEST)}
        files.append(tmp_path / "probes" / f"{name}.json")
        files[-1].parent.mkdir(exist_ok=True)
        files[-1].write_text(json.dumps(record))
    summary = summarize_probes(load_probes(files))
    for file in files:
        record = json.loads(file.read_text())
        for name, probe in record["hidden"].items():
            cells = summary["tasks"]["Toy"]["hidden"][name]["features"][record["feature"]]["bins"]
            for label, b in probe["bins"].items():
                scores = [e["score"] for e in b["episodes"]]
                assert cells[label]["rate"] == pytest.approx(np.mean(scores))
                assert cells[label]["ci_low"] <= cells[label]["rate"] <= cells[label]["ci_high"]
                assert min(scores) <= cells[label]["ci_low"] and cells[label]["ci_high"] <= max(scores)
                assert cells[label]["episodes"] == len(TEST) * REPLAYS
    report = write_probe_report(summary, tmp_path).read_text()
    signal = summary["tasks"]["Toy"]["hidden"]["h"]["features"]["signal"]["bins"]["0-4"]
    assert "## Toy: h (R²)" in report and "## Toy: k (accuracy)" in report
    assert "| signal (9) | " in report and f"{signal['rate']:.2f} [{signal['ci_low']:.2f}, " in report
    assert (tmp_path / "probes_Toy.png").stat().st_size > 0
    assert json.loads((tmp_path / "probes.json").read_text()) == json.loads(json.dumps(summary))

    other = json.loads(files[1].read_text()) | {"settings": {"seed": 1}}
    files[1].write_text(json.dumps(other))
    with pytest.raises(ValueError, match="settings differ"):
        summarize_probes(load_probes(files))
