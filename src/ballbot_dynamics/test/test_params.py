import math

import pytest

from ballbot_dynamics import load_model, load_params
from ballbot_dynamics.config import load_yaml, package_config_path


def test_table_3_1_values():
    p = load_params("ballbot")
    assert p["l"] == 0.69 and p["r"] == 0.106 and p["m_b"] == 51.66 and p["K_t"] == 2.128
    assert p["I_xx"] == 12.59 and p["I_yy"] == 12.48 and p["I_zz"] == 0.66
    assert load_params("ballbot_3d") == p == load_params("planar_ballbot")


def test_table_a_1_values_and_override():
    p = load_params("ballbot_arms")
    assert p["m_b"] == 70.3 and p["l"] == 0.87 and p["d_y"] == 0.18415 and p["d_z"] == 1.3
    assert load_params("ballbot_arms", {"m_a": 2.0})["m_a"] == 2.0
    heavy = load_model("ballbot_3d_arms", {"m_a": 2.0})
    assert heavy.params["m_a"] == 2.0
    assert heavy is load_model("ballbot_3d_arms", {"m_a": 2.0})  # cached per parameter set
    assert heavy is not load_model("ballbot_3d_arms")


@pytest.mark.parametrize("overrides, word", [
    ({"no_such_key": 1.0}, "unknown"),
    ({"m_b": 0.0}, "> 0"),
    ({"m_w": -1.0}, "> 0"),
    ({"l": math.nan}, "finite"),
    ({"m_b": math.inf}, "finite"),
    ({"D_v": -0.1}, ">= 0"),
    ({"m_b": "heavy"}, "number"),
])
def test_validation(overrides, word):
    with pytest.raises(ValueError, match=word):
        load_params("ballbot", overrides)


def test_unknown_set():
    with pytest.raises(ValueError, match="unknown"):
        load_params("unicycle")
    with pytest.raises(ValueError, match="unknown model"):
        load_model("unicycle")


def test_config_helper():
    path = package_config_path("ballbot_dynamics", "ballbot.yaml")
    assert path.is_file() and path.parent.name == "config"
    assert load_yaml("ballbot_dynamics", "cart_pole.yaml")["m_c"] == 1.0
    with pytest.raises(FileNotFoundError) as err:
        package_config_path("ballbot_dynamics", "nope.yaml")
    assert "nope.yaml" in str(err.value) and "share" in str(err.value)
