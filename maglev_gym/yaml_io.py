"""YAML reading with YAML 1.2's numbers: PyYAML follows YAML 1.1, where ``5e-3`` (no dot)
is a string, so a hand-written preset or hyperparameter file saying ``a: 5e-3`` would be
refused as "not a number". :func:`safe_load` is ``yaml.safe_load`` with floats resolved as
YAML 1.2 (and Python, and every other tool) read them."""

from __future__ import annotations

import re
from typing import Any

import yaml

__all__ = ["safe_load"]


class _Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` whose implicit float also matches exponents without a dot."""


# PyYAML's float pattern with the mantissa's dot optional where an exponent follows
_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)[eE][-+]?[0-9]+
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_Loader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def safe_load(text: str) -> Any:
    """``yaml.safe_load(text)`` with YAML 1.2 floats (``1e-3`` is the number 0.001)."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506  (a SafeLoader subclass)
