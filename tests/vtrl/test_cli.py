"""A recipe's command line from its ``Args``: the preset gives the defaults, flags override them."""

import dataclasses

import pytest

from vtrl.training.cli import parse_args


@dataclasses.dataclass
class Args:
    """A recipe."""

    task: str
    """The task."""
    steps: int = 5
    """Training steps."""
    batch_size: int = 3
    preset: str = "quick"
    """Preset."""


@pytest.fixture
def preset(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("steps = 70\nbatch_size = 9\n")
    return str(path)


def test_the_preset_gives_the_defaults_and_flags_override_them(preset):
    assert parse_args(Args, ["--task", "T", "--preset", preset]) == Args("T", 70, 9, preset)
    assert parse_args(Args, ["--task", "T", f"--preset={preset}", "--steps", "8"]) == Args("T", 8, 9, preset)


def test_help_shows_the_presets_values(preset, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")  # one line per flag
    with pytest.raises(SystemExit) as exit:
        parse_args(Args, ["--preset", preset, "--help"])
    assert exit.value.code == 0
    text = capsys.readouterr().out
    assert "Training steps. (default: 70)" in text and "--task STR" in text


def test_a_missing_required_flag_and_an_unknown_preset_key_are_errors(preset, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit:
        parse_args(Args, ["--preset", preset])
    assert exit.value.code == 2 and "--task" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("step = 1\n")
    with pytest.raises(ValueError, match=r"unknown keys \['step'\]"):
        parse_args(Args, ["--task", "T", "--preset", str(bad)])
