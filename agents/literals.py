"""Values written as text: the zoo's ``dict(...)`` strings and the command line's ``k:v`` values.

Neither runs code. Both read Python literals through :mod:`ast`; a ``dict(...)`` string may
also name a class of ``torch`` as ``nn.<Name>`` or ``th.<module>.<Name>`` (rl-baselines3-zoo
writes ``policy_kwargs: "dict(activation_fn=nn.Tanh)"``), which is looked up, never evaluated.
"""

from __future__ import annotations

import ast
from typing import Any

__all__ = ["cli_value", "dict_string"]

#: the names a ``dict(...)`` string may start an attribute chain with, and the module each means
_MODULE_NAMES = {"nn": "torch.nn", "th": "torch", "torch": "torch"}


def dict_string(text: str, what: str) -> dict:
    """``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"`` or ``"{'a': 1}"`` as a dict.

    Values may be literals, nested ``dict(...)`` calls, lists and tuples of them, and torch
    classes (``nn.Tanh``, ``th.optim.Adam``). ``ValueError`` names ``what``, the text and the
    part that is none of these.
    """
    try:
        node = ast.parse(str(text).strip(), mode="eval").body
    except SyntaxError as exc:
        raise ValueError(f"{what}: cannot read {text!r} as dict(...) ({exc.msg})") from None
    value = _value(node, what, text)
    if not isinstance(value, dict):
        raise ValueError(f"{what}: expected dict(...) or {{...}}, got {text!r}")
    return value


def _value(node: ast.AST, what: str, text: str) -> Any:
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" \
            and not node.args and all(kw.arg is not None for kw in node.keywords):
        return _unique([(kw.arg, _value(kw.value, what, text)) for kw in node.keywords], what, text)
    if isinstance(node, ast.Dict) and all(k is not None for k in node.keys):
        return _unique([(_value(k, what, text), _value(v, what, text)) for k, v in zip(node.keys, node.values, strict=True)],
                       what, text)
    if isinstance(node, ast.List):
        return [_value(e, what, text) for e in node.elts]
    if isinstance(node, ast.Tuple):
        return tuple(_value(e, what, text) for e in node.elts)
    if isinstance(node, ast.Attribute):
        return _torch_class(node, what, text)
    try:
        return ast.literal_eval(node)
    except ValueError:
        raise ValueError(f"{what}: cannot read {text!r}: {ast.unparse(node)!r} is not a literal, "
                         "dict(...) or a torch class (nn.<Name>)") from None


def _unique(items: list[tuple[Any, Any]], what: str, text: str) -> dict:
    """``items`` as a dict, refusing a key given twice (``dict(net_arch=[64], net_arch=[256])``
    would keep the last without a word, as the YAML reader refuses to)."""
    out: dict = {}
    for key, value in items:
        if not isinstance(key, (str, int, float, bool, type(None))):  # a list would be unhashable: a TypeError
            raise ValueError(f"{what}: cannot read {text!r}: the key {key!r} is not a name or a number")
        if key in out:
            raise ValueError(f"{what}: cannot read {text!r}: the key {key!r} is given twice")
        out[key] = value
    return out


def _torch_class(node: ast.Attribute, what: str, text: str) -> type:
    """``nn.Tanh`` -> ``torch.nn.Tanh``: an attribute chain from a module name, ending at a class."""
    import importlib

    chain: list[str] = []
    cur: ast.AST = node
    while isinstance(cur, ast.Attribute):
        chain.insert(0, cur.attr)
        cur = cur.value
    dotted = ast.unparse(node)
    if not isinstance(cur, ast.Name) or cur.id not in _MODULE_NAMES:
        raise ValueError(f"{what}: cannot read {text!r}: only nn.<Name> or th.<module>.<Name> may be named, "
                         f"not {dotted!r}")
    if any(attr.startswith("_") for attr in chain):  # __class__, __base__, __spec__ lead out of torch
        raise ValueError(f"{what}: cannot read {text!r}: {dotted!r} names a private attribute (only public torch "
                         "classes, nn.<Name>, may be named)")
    obj: Any = importlib.import_module(_MODULE_NAMES[cur.id])
    for attr in chain:
        obj = getattr(obj, attr, None)
    # torch's own classes only: torch's modules also hold others' (th.multiprocessing.Process)
    if not isinstance(obj, type) or not str(getattr(obj, "__module__", "")).split(".")[0] == "torch":
        raise ValueError(f"{what}: cannot read {text!r}: {dotted!r} is not a torch class")
    return obj


def cli_value(raw: str) -> Any:
    """A ``k:v`` value from the command line: a Python literal (``3``, ``0.5``, ``True``,
    ``'text'``, ``[1, 2]``, ``{'a': 1}``); ``true``/``false`` in any case are bools and
    ``none``/``null`` is None, as in YAML; a ``dict(...)`` string stays text (its reader
    parses it); any other bare word is a string (``reset``). ``ValueError`` for a value that
    looks like a literal but is not one, saying what is allowed."""
    try:
        return ast.literal_eval(raw)
    except (ValueError, SyntaxError):
        pass
    word = raw.strip()
    if word.lower() in ("true", "false"):
        return word.lower() == "true"
    if word.lower() in ("none", "null"):
        return None
    if word.startswith("dict(") and word.endswith(")"):
        return word
    if word == "" or any(c in word for c in "[]{}()'\","):
        raise ValueError("a Python literal: 3, 0.5, true, 'text', [1, 2], {'a': 1}; quote strings for "
                         "the shell, e.g. preset:\"'textbook'\"")
    return word
