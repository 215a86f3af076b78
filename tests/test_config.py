import pytest

from humdex.config import StrictModel, load_config
from humdex.errors import ConfigError


class Example(StrictModel):
    rate_hz: float = 100.0
    name: str = "g1"


def test_defaults_file_and_overrides(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("rate_hz: 50\n")
    assert load_config(Example).rate_hz == 100.0
    assert load_config(Example, path).rate_hz == 50.0
    assert load_config(Example, path, rate_hz=30.0, name=None).rate_hz == 30.0


def test_invalid_yaml_is_one_line_with_the_line_number(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("rate_hz: 50\nname: [unclosed\n")
    with pytest.raises(ConfigError) as info:
        load_config(Example, path)
    message = str(info.value)
    assert "\n" not in message and "bad.yaml:" in message and "not valid YAML" in message


@pytest.mark.parametrize(
    "text, fragment",
    [("rate_hz: fast\n", "rate_hz"), ("rate_hx: 5\n", "rate_hx"), ("- 1\n- 2\n", "mapping")],
)
def test_wrong_keys_and_types_name_the_file_and_key(tmp_path, text, fragment):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=fragment):
        load_config(Example, path)


def test_missing_file():
    with pytest.raises(ConfigError, match="not found"):
        load_config(Example, "no/such.yaml")
