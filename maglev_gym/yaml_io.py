"""YAML reading with YAML 1.2's numbers: PyYAML follows YAML 1.1, where ``5e-3`` (no dot)
is a string, so a hand-written preset or hyperparameter file saying ``a: 5e-3`` would be
refused as "not a number". :func:`safe_load` is ``yaml.safe_load`` with floats resolved as
YAML 1.2 (and Python, and every other tool) read them, and a key twice in a mapping an error."""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import yaml

__all__ = ["safe_load", "yaml_number"]


class _Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` whose implicit float also matches exponents without a dot, and which
    refuses a key given twice in one mapping (PyYAML keeps the last silently: a hand edit that
    adds ``R:`` again would override the first without a word)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":  # ``<<: *defaults``: merged keys may be overridden
                continue
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:  # an unhashable key: the base class reports it
                break
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark, f"found the key {key!r} twice", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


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
    """``yaml.safe_load(text)`` with YAML 1.2 floats (``1e-3`` is the number 0.001); a key given
    twice in one mapping raises ``yaml.YAMLError``."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506  (a SafeLoader subclass)


#: a number in exponent form, which PyYAML's own (YAML 1.1) loader leaves as text: ``1e5``,
#: ``3e-4``, ``1.0e5`` (its floats need a dot and a signed exponent)
_EXPONENT_TEXT = re.compile(r"[+-]?[0-9]+(\.[0-9]*)?[eE][+-]?[0-9]+")


def yaml_number(value: Any) -> float:
    """``value`` as a float if it is a real number (not a bool) or the text of one in exponent
    form (:data:`_EXPONENT_TEXT`: :func:`safe_load` reads it as a number, an entry read by
    PyYAML's own loader, as rl-zoo's, holds the text); else NaN. Other text ("512", a quoted
    number) is a mistake, not a number."""
    if isinstance(value, str) and _EXPONENT_TEXT.fullmatch(value.strip()):
        return float(value)
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_)):
        return float(value)
    return math.nan
