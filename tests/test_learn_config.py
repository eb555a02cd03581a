"""geofmap_learn.config: TrainConfig's normalisation of NumPy values, its TOML round trip, and
load_config's refusal of a YAML file that is not a mapping."""

import io

import numpy as np
import pytest

from geofmap_learn.config import TrainConfig, load_config

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib


def test_numpy_subclass_values_become_plain_python():
    """np.float64 is a float and np.str_ a str: kept as such, config.toml read ``lr = np.float64(0.002)``
    (invalid TOML) and a checkpoint holding the config could not be read with ``weights_only=True``."""
    torch = pytest.importorskip("torch")
    cfg = TrainConfig(lr=np.float64(0.002), root=np.str_("/data"), iterations=np.int64(5), smooth=np.bool_(True))
    assert [type(getattr(cfg, k)) for k in ("lr", "root", "iterations", "smooth")] == [float, str, int, bool]
    assert TrainConfig.from_dict(tomllib.loads(cfg.to_toml())) == cfg
    buf = io.BytesIO()
    torch.save({"config": cfg.to_dict()}, buf)
    buf.seek(0)
    assert torch.load(buf, weights_only=True)["config"] == cfg.to_dict()


@pytest.mark.parametrize("root", ["/data/\U0001F600/FAUST_r", "a\x7fb\tc\"d\\e\u00e9\n", "\\ud83d"])
def test_to_toml_round_trips_any_string(root):
    """A character outside the BMP was written as a JSON surrogate pair, which TOML refuses."""
    cfg = TrainConfig(root=root, align_to="tr_reg_000")
    assert TrainConfig.from_dict(tomllib.loads(cfg.to_toml())) == cfg
    assert cfg.to_toml().isascii()


@pytest.mark.parametrize("text,kind", [("[]\n", "list"), ("false\n", "bool"), ("0\n", "int"), ("''\n", "str")])
def test_yaml_that_is_not_a_mapping_is_refused(tmp_path, text, kind):
    """``safe_load(...) or {}`` read these as an empty mapping: the default config, silently."""
    pytest.importorskip("yaml")
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(TypeError, match=f"a config must be a mapping, got {kind}"):
        load_config(path)
    path.write_text("")  # an empty file: the defaults
    assert load_config(path) == TrainConfig()


def test_unknown_keys_of_mixed_types_are_named(tmp_path):
    """sorted() of int and str keys raised ``'<' not supported`` in place of naming them."""
    pytest.importorskip("yaml")
    path = tmp_path / "c.yaml"
    path.write_text("1: 2\nfoo: 3\n")
    with pytest.raises(ValueError, match=r"unknown config key\(s\): \[1, 'foo'\]"):
        load_config(path)
