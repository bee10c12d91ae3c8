"""train.py's --hyperparams and --set: a --set table merges into the recipe's, and bad hyperparameters
are refused in one line before a run folder is made (a new user's trial)."""

import json

import pytest

import train
from baselines.hyperparameters import load_hyperparams, merge_overrides
from baselines.training import HYPERPARAMS_DIR
from baselines.wrappers import MIX_NAME

ENV = "GreenSpray/LateralCrossing-v0"
BASE = {"n_timesteps": 2048, "n_envs": 2, "policy": "MlpPolicy"}


def _file(tmp_path, text: str):
    p = tmp_path / "hp.yaml"
    p.write_text(text)
    return str(p)


def _entry(tmp_path, **hp):
    return _file(tmp_path, json.dumps({"default": BASE | hp}))  # (JSON is YAML)


def _refused(tmp_path, capsys, *argv: str) -> str:
    """train.py's exit status is not 0, stderr is one line, and no run folder was made; that line."""
    runs = tmp_path / "runs"
    rc = train.main(["--algo", "ppo", "--env", ENV, "--runs-dir", str(runs), "--no-progress-bar", *argv])
    err = capsys.readouterr().err.strip()
    assert rc != 0
    assert len(err.splitlines()) == 1, err
    assert not runs.exists() or not any(runs.iterdir())
    return err


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("default:\n  n_timesteps: 2048\n  n_envs: 2\n  learning_rate: [1e-3\n", "not valid YAML"),  # a yaml traceback
        ("default: 3\n", "[default]: must be a table of hyperparameters, got int 3"),  # TypeError: not iterable
        ("- a\n- b\n", "must be a table keyed by env id"),
    ],
)
def test_a_hyperparameter_file_that_is_not_a_table_of_tables_is_refused_in_one_line(tmp_path, capsys, text, says):
    p = _file(tmp_path, text)
    err = _refused(tmp_path, capsys, "--hyperparams", p)
    assert says in err and p in err


@pytest.mark.parametrize(
    ("hp", "extra", "says"),
    [  # each was a traceback with the run folder left 'failed'
        ({"policy_kwargs": {"activation_fn": "Relu"}}, [], "activation_fn: torch.nn has no activation class 'Relu' "
                                                           "(did you mean ReLU?)"),
        ({"policy": "CnnPolicy"}, [], "policy: CnnPolicy takes image observations"),
        ({"policy": "BigPolicy"}, [], "policy: 'BigPolicy' is not a PPO policy"),
        ({}, ['policy_kwargs={"foo": 1}'], "policy_kwargs.foo: unknown option of PPO's MlpPolicy"),
        ({}, ['policy_kwargs={"net_arch": [64, "a"]}'], "policy_kwargs.net_arch: a list of layer sizes"),
        ({}, ['policy_kwargs={"optimizer_class": "Adam"}'], "hyperparameters: PPO cannot be built with them"),
    ],
)
def test_a_bad_policy_or_policy_kwargs_is_refused_before_the_run_folder(tmp_path, capsys, hp, extra, says):
    sets = [a for e in extra for a in ("--set", e)]
    err = _refused(tmp_path, capsys, "--hyperparams", _entry(tmp_path, **hp), *sets)
    assert says in err, err


def test_the_unknown_key_message_lists_no_key_that_is_then_refused(tmp_path, capsys):
    err = _refused(tmp_path, capsys, "--hyperparams", _entry(tmp_path, learnin_rate=1e-3))
    assert "learnin_rate: unknown hyperparameter for PPO" in err and "learning_rate" in err
    assert "seed" not in err.split("valid:")[1]  # (--set seed=N is refused: the run's seed is --seed)


def test_set_merges_a_table_into_the_recipes_and_says_what_it_changed(tmp_path, capsys, monkeypatch):
    """train.py --help's own example dropped the mix recipe's speed actions, observation blocks,
    criteria reward, stall truncation, balance, random_start and minimal info."""
    import baselines.training as training

    seen = {}

    def session(args, hp, run_dir, *rest):
        seen["hp"] = hp
        return run_dir

    monkeypatch.setattr(training, "_run_session", session)
    recipe = load_hyperparams("ppo", MIX_NAME)
    argv = ["--algo", "ppo", "--env", MIX_NAME, "--runs-dir", str(tmp_path), "--run-name", "r",
            "--set", 'env_kwargs={"reward": {"harsh_accel": 0.005}}', "--set", 'policy_kwargs={"log_std_init": -2}']
    assert train.main(argv) == 0
    hp = seen["hp"]
    want = json.loads(json.dumps(recipe["env_kwargs"]))
    want["reward"]["harsh_accel"] = 0.005
    assert hp["env_kwargs"] == want and hp["env_kwargs"]["reward"]["stall_truncate_s"] == 10.0
    assert hp["policy_kwargs"] == recipe["policy_kwargs"] | {"log_std_init": -2}
    notes = [line for line in capsys.readouterr().err.splitlines() if line.startswith("note: --set")]
    assert len(notes) == 1
    assert "env_kwargs.reward.harsh_accel: (unset) -> 0.005" in notes[0]
    assert "policy_kwargs.log_std_init: -1.0 -> -2" in notes[0]


def test_a_null_removes_its_key_and_other_values_replace():
    base = {"env_kwargs": {"reward": {"a": 1}, "info_level": "minimal"}, "normalize": {"norm_obs": True}, "n": 1}
    hp, changes = merge_overrides(base, {"env_kwargs": {"reward": None}, "normalize": False, "n": [2]})
    assert hp == {"env_kwargs": {"info_level": "minimal"}, "normalize": False, "n": [2]}
    assert len(changes) == 3 and base["env_kwargs"]["reward"] == {"a": 1}  # (the recipe itself untouched)


def test_the_default_hyperparams_folder_the_help_names_is_accepted(capsys):
    assert load_hyperparams("ppo", MIX_NAME, "baselines/hyperparams") == load_hyperparams("ppo", MIX_NAME)
    assert load_hyperparams("sac", ENV, HYPERPARAMS_DIR) == load_hyperparams("sac", ENV)
    with pytest.raises(SystemExit):
        train.parse_args(["--help"])
    assert "a folder of {algo}.yaml files (default: baselines/hyperparams)" in " ".join(capsys.readouterr().out.split())
