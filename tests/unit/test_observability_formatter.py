"""The log formatter's choice: json or text; anything else is the deployment's mistake (ConfigError), never a 422."""

import logging

import pytest

from bodyatlas.errors import ConfigError, InputError
from bodyatlas.observability import TEXT_FORMAT, JsonFormatter, formatter


def test_the_two_formats():
    assert isinstance(formatter("json"), JsonFormatter)
    text = formatter("text")
    assert type(text) is logging.Formatter and text._fmt == TEXT_FORMAT


def test_an_unknown_log_format_is_a_config_error_not_an_input_error():
    with pytest.raises(ConfigError, match="unknown log format 'xml': use json or text") as caught:
        formatter("xml")
    assert not isinstance(caught.value, InputError)
    assert isinstance(caught.value, ValueError)
