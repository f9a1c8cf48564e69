"""Loading agents never runs code from their files; tampered or inconsistent files are refused.

The attack files are built from the committed models: a pickle whose ``__reduce__`` creates a
marker file is placed where stable-baselines3 would unpickle it. The first test shows that
the payload is live (SB3's own JSON decoder runs it); the others that ``agents.load`` never
does, and either loads the model as it was or refuses the file with a message naming why.
"""

from __future__ import annotations

import base64
import io
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import agents
import auv_envs  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "agents" / "models"
COMMITTED = sorted(MODELS.glob("*.zip"))
SEED_MODELS = sorted((MODELS / "seeds").glob("*.zip"))


class Payload:
    """Unpickling this calls ``open(marker, "w")``: the file appears if anything unpickles it."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _blob(marker: Path) -> dict:
    return {":type:": "<class 'abc.ABCMeta'>", ":serialized:": base64.b64encode(pickle.dumps(Payload(marker))).decode()}


def _rewrite(src: Path, dst: Path, *, data=None, members: dict[str, bytes] | None = None) -> Path:
    """A copy of the model ``src`` (zip + metadata) at ``dst`` with its ``data`` or members replaced."""
    with zipfile.ZipFile(src) as archive:
        contents = {name: archive.read(name) for name in archive.namelist()}
    if data is not None:
        contents["data"] = data(json.loads(contents["data"])) if callable(data) else data
        if not isinstance(contents["data"], bytes):
            contents["data"] = json.dumps(contents["data"]).encode()
    contents.update(members or {})
    with zipfile.ZipFile(dst, "w") as archive:
        for name, blob in contents.items():
            archive.writestr(name, blob)
    shutil.copy(agents.metadata_path(src), agents.metadata_path(dst))
    return dst


def _observations(policy: agents.LearnedPolicy) -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.uniform(-3.0, 3.0, size=(64, policy.feature_map.dim)).astype(np.float32)


def test_the_payload_is_live(tmp_path: Path) -> None:
    """The attack is real: SB3's decoder of ``data`` runs the payload (so the tests below can fail)."""
    from stable_baselines3.common.save_util import json_to_data

    marker = tmp_path / "marker"
    json_to_data(json.dumps({"policy_class": _blob(marker)}))
    assert marker.exists()


@pytest.mark.parametrize("field", ["policy_class", "observation_space", "lr_schedule", "clip_range"])
def test_tampered_serialized_field_is_never_unpickled(field: str, tmp_path: Path) -> None:
    src = MODELS / "bauv-ppo-state.zip"
    marker = tmp_path / "marker"
    tampered = _rewrite(src, tmp_path / "tampered.zip", data=lambda d: {**d, field: _blob(marker)})
    policy = agents.load(tampered)
    assert not marker.exists()
    # ...and the rebuilt model is the committed one: same weights, same actions.
    reference = agents.load(src)
    obs = _observations(policy)
    expected = reference.model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(policy.model.predict(obs, deterministic=True)[0], expected)


def _refused(path: Path, match: str, marker: Path | None = None) -> None:
    with pytest.raises(ValueError, match=match):
        agents.load(path)
    if marker is not None:
        assert not marker.exists()


def test_unknown_serialized_field_is_refused(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    tampered = _rewrite(MODELS / "bauv-ppo-state.zip", tmp_path / "t.zip", data=lambda d: {**d, "extra": _blob(marker)})
    _refused(tampered, "field 'extra' is a pickle this loader cannot rebuild", marker)


def test_pickled_object_in_a_tensor_file_is_refused(tmp_path: Path) -> None:
    import torch

    marker = tmp_path / "marker"
    buffer = io.BytesIO()
    torch.save({"weight": Payload(marker)}, buffer)
    tampered = _rewrite(MODELS / "dive-ppo.zip", tmp_path / "t.zip", members={"policy.pth": buffer.getvalue()})
    _refused(tampered, "policy.pth is not a plain tensor file", marker)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda d: {**d, "env": "BAUVYaw-v0"}, r"field\(s\) \['env'\] that stable-baselines3 never saves"),
        (lambda d: {k: v for k, v in d.items() if k != "observation_space"}, "lacks .*observation_space"),
        (lambda d: {**d, "num_timesteps": 5}, "num_timesteps 800000 of the metadata does not match the zip's 5"),
        (lambda d: {**d, "policy_kwargs": {"net_arch": [8]}}, "policy_kwargs of the zip .* differ"),
        (lambda d: [1, 2], "data must be a JSON object"),
        (b"{not json", "data is not JSON"),
    ],
)
def test_tampered_data_is_refused(change, match: str, tmp_path: Path) -> None:
    _refused(_rewrite(MODELS / "bauv-ppo-state.zip", tmp_path / "t.zip", data=change), match)


def test_corrupt_zip_is_refused(tmp_path: Path) -> None:
    src = MODELS / "bauv-ppo-state.zip"
    bad = tmp_path / "bad.zip"
    bad.write_bytes(src.read_bytes()[:4000])  # truncated
    shutil.copy(agents.metadata_path(src), agents.metadata_path(bad))
    _refused(bad, "not a readable model zip")


def _with_meta(tmp_path: Path, name: str, change) -> Path:
    src = MODELS / f"{name}.zip"
    dst = tmp_path / f"{name}.zip"
    shutil.copy(src, dst)
    meta = json.loads(agents.metadata_path(src).read_text())
    change(meta)
    agents.metadata_path(dst).write_text(json.dumps(meta))
    return dst


def _set(key, value):
    def change(meta):
        meta[key] = value

    return change


#: (model, change of its metadata, message); the first group is refused by read_metadata already
#: (so train.py --resume refuses it before anything is written), the second when the zip is compared.
METADATA_CASES = [
    (
        "bauv-ppo-state",
        _set("control_limit", -1.0),
        r"control_limit must be a finite real number in \(0, inf.*got -1.0",
    ),
    ("bauv-ppo-state", _set("control_limit", 0), "control_limit must be"),
    ("bauv-ppo-state", _set("control_limit", "1.0"), "control_limit must be"),
    ("bauv-ppo-state", lambda m: m.pop("features"), "features is missing"),
    ("bauv-ppo-state", lambda m: m["features"].update(n_stack=0), "features.n_stack must be"),
    ("bauv-ppo-state", lambda m: m["features"].update(size=3), r"features: unknown field\(s\) \['size'\]"),
    ("bauv-ppo-state", _set("algo", "dqn"), "algo must be one of"),
    ("bauv-ppo-state", _set("num_timesteps", -3), "num_timesteps must be"),
    (
        "bauv-ppo-state",
        _set("normalization", {"norm_obs": True, "mean": [0.0] * 7, "var": [1.0] * 6 + [-1.0], "epsilon": 1e-8}),
        r"normalization.var\[6\] must be a finite real number in \[0, inf\]",
    ),
    (
        "bauv-ppo-state",
        _set("normalization", {"norm_obs": True, "mean": [float("nan")] * 7, "var": [1.0] * 7, "epsilon": 1e-8}),
        r"normalization.mean\[0\] must be a finite real number",
    ),
    (
        "bauv-ppo-state",
        _set("normalization", {"norm_obs": True, "mean": [0.0] * 3, "var": [1.0] * 3, "epsilon": 1e-8}),
        "normalization.mean must be a list of 7 numbers",
    ),
    ("dive-ppo", lambda m: m["normalization"].update(return_var=float("inf")), "normalization.return_var must be"),
]
ZIP_CASES = [
    ("bauv-ppo-state", _set("algo", "sac"), "algo 'sac' of the metadata does not match the zip .*ppo model"),
    ("bauv-ppo-state", _set("num_timesteps", 7), "num_timesteps 7 of the metadata does not match the zip's 800000"),
    ("bauv-ppo-state", lambda m: m["hyperparams"].update(policy="EvilPolicy"), "hyperparams.policy must be one"),
    (
        "bauv-ppo-state",
        lambda m: m["hyperparams"].update(policy_kwargs="dict(net_arch=th.os.system('true'))"),
        r"the only call allowed is dict\(...\)",
    ),
    (
        "bauv-ppo-state",
        lambda m: m["hyperparams"].update(policy_kwargs="dict(net_arch=dict(pi=[8], vf=[8]))"),
        "policy_kwargs of the zip .* differ from the metadata's",
    ),
    ("bauv-ppo-state", lambda m: m["features"].update(n_stack=2), r"observation_space has shape \(7,\).* \(14,\)"),
]


@pytest.mark.parametrize(("name", "change", "match"), METADATA_CASES + ZIP_CASES)
def test_inconsistent_metadata_is_refused(name: str, change, match: str, tmp_path: Path) -> None:
    path = _with_meta(tmp_path, name, change)
    with pytest.raises(ValueError, match=match):
        agents.load(path, gym.make("BAUVYaw-v0" if name.startswith("bauv") else "DivePlane-v0"))
    if (name, change, match) in METADATA_CASES:
        with pytest.raises(ValueError, match=match):
            agents.read_metadata(path)


def test_learned_policy_refuses_a_non_positive_control_limit() -> None:
    policy = agents.load(MODELS / "bauv-ppo-state.zip")
    env = gym.make("BAUVYaw-v0")
    for bad in (-1.0, 0.0, float("nan")):
        with pytest.raises(ValueError, match="control_limit must be"):
            agents.LearnedPolicy(env, policy.model, policy.feature_map, control_limit=bad)


@pytest.mark.parametrize("model", COMMITTED + SEED_MODELS, ids=lambda p: p.stem)
def test_committed_models_load_as_their_algorithm_loads_them(model: Path) -> None:
    """The safe loader gives the network that SB3's own (unpickling) loader gives for the trusted
    files: every committed model (PPO, SAC, TQC, RecurrentPPO; the LSTM ones act from a fresh state)."""
    meta = agents.read_metadata(model)
    cls = agents.algorithm_class(meta["algo"])
    policy = agents.load(model)
    reference = cls.load(model, device="cpu")
    ours, theirs = policy.model.policy.state_dict(), reference.policy.state_dict()
    assert ours.keys() == theirs.keys()
    for key in theirs:
        assert bool((ours[key] == theirs[key]).all()), key
    obs = _observations(policy)
    np.testing.assert_array_equal(
        policy.model.predict(obs, deterministic=True)[0], reference.predict(obs, deterministic=True)[0]
    )
    assert policy.model.num_timesteps == reference.num_timesteps == meta["num_timesteps"]
    assert policy.model.observation_space == reference.observation_space
    assert policy.model.action_space == reference.action_space
