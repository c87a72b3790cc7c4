"""agents.literals: dict(...) strings and k:v values read without running code."""

from __future__ import annotations

import pytest
import torch

from agents.literals import cli_value, dict_string


def test_dict_strings_hold_literals_nested_dicts_and_torch_classes():
    text = "dict(net_arch=dict(pi=[64, 64], vf=[32]), log_std_init=-0.5, ortho_init=False, " \
           "activation_fn=nn.Tanh, optimizer_class=th.optim.Adam, pair=(1, 'a'), extra={'k': None})"
    assert dict_string(text, "policy_kwargs") == {
        "net_arch": {"pi": [64, 64], "vf": [32]}, "log_std_init": -0.5, "ortho_init": False,
        "activation_fn": torch.nn.Tanh, "optimizer_class": torch.optim.Adam, "pair": (1, "a"), "extra": {"k": None}}
    assert dict_string("{'scale': 1}", "residual") == {"scale": 1}


@pytest.mark.parametrize(
    "text, message",
    [
        ("dict(a=__import__('os').system('true'))", "is not a literal"),
        ("dict(a=os.system)", "only nn.<Name>"),
        ("dict(a=nn.functional)", "is not a torch class"),  # a module, not a class
        ("dict(a=nn.NoSuchLayer)", "is not a torch class"),
        ("dict(a=1", "cannot read"),
        ("[1, 2]", "expected dict"),
        ("dict(**x)", "is not a literal"),
        # dunder chains and other packages' classes reached through torch's modules
        ("dict(a=nn.Module.__base__)", "names a private attribute"),  # object
        ("dict(a=th.__spec__.loader.__class__)", "names a private attribute"),
        ("dict(a=th.multiprocessing.Process)", "is not a torch class"),  # multiprocessing's
        # a key twice would keep the last without a word (the YAML reader refuses it too)
        ("dict(net_arch=[64], net_arch=[256])", "the key 'net_arch' is given twice"),
        ("{'a': 1, 'a': 2}", "the key 'a' is given twice"),
        ("{[1]: 2}", r"the key \[1\] is not a name or a number"),  # was TypeError: unhashable type
    ],
)
def test_dict_strings_refuse_code(text, message):
    with pytest.raises(ValueError, match=message) as exc:
        dict_string(text, "policy_kwargs")
    assert str(exc.value).startswith("policy_kwargs: ")


@pytest.mark.parametrize(
    "raw, value",
    [
        ("3", 3), ("0.5", 0.5), ("1e-3", 1e-3), ("True", True), ("'text'", "text"), ("[1, 2]", [1, 2]),
        ("false", False), ("FALSE", False), ("true", True), ("null", None), ("None", None),
        ("'false'", "false"),  # quoted: the text, which a bool field refuses
        ("reset", "reset"), ("dict(net_arch=[8])", "dict(net_arch=[8])"),
    ],
)
def test_cli_values(raw, value):
    assert cli_value(raw) == value and type(cli_value(raw)) is type(value)


@pytest.mark.parametrize("raw", ["'textbook", "[1, 2", "", "a,b"])
def test_malformed_cli_values_say_what_is_allowed(raw):
    with pytest.raises(ValueError, match="a Python literal"):
        cli_value(raw)
