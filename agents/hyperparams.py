"""Hyperparameters in the format RL Baselines3 Zoo reads (``agents/hyperparams/<algo>.yml``).

A Zoo file maps an env id to SB3 keyword arguments plus Zoo's own keys (``n_envs``,
``n_timesteps``, ``policy``, ``normalize``); ``policy_kwargs`` and ``normalize`` may be Python
expression strings such as ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``. Zoo ``eval``s
them; we parse them with a small literal evaluator that knows ``dict``, literals and ``nn.<Module>``
and refuses anything else.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

import yaml

__all__ = ["ENV_ID", "ZOO_KEYS", "HYPERPARAMS_DIR", "load_hyperparams", "parse_expression"]

ENV_ID = "QuadAttitudeFaultResidual-v0"
HYPERPARAMS_DIR = Path(__file__).with_name("hyperparams")
#: Zoo's keys that are not SB3 constructor arguments.
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize")


def parse_expression(text: str) -> Any:
    """Evaluate a Zoo expression string made of literals, ``dict(...)`` and ``nn.<Name>``."""
    from torch import nn

    def ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -ev(node.operand)
        if isinstance(node, (ast.List, ast.Tuple)):
            items = [ev(e) for e in node.elts]
            return items if isinstance(node, ast.List) else tuple(items)
        if isinstance(node, ast.Dict):
            return {ev(k): ev(v) for k, v in zip(node.keys, node.values) if k is not None}
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
            return {kw.arg: ev(kw.value) for kw in node.keywords}
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "nn":
            module = getattr(nn, node.attr, None)
            if isinstance(module, type) and issubclass(module, nn.Module):
                return module
        raise ValueError(f"unsupported expression {ast.unparse(node)!r} in {text!r} (literals, dict(...), nn.<Module>)")

    return ev(ast.parse(text, mode="eval").body)


def load_hyperparams(algo: str, path: str | Path | None = None, env_id: str = ENV_ID) -> dict[str, Any]:
    """The entry for ``env_id`` in a Zoo hyperparameter file, expression strings parsed.

    ``path`` defaults to ``agents/hyperparams/<algo>.yml``.
    """
    file = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    if not file.is_file():
        raise FileNotFoundError(
            f"no hyperparameter file {file} (shipped: {sorted(p.name for p in HYPERPARAMS_DIR.glob('*.yml'))})"
        )
    data = yaml.safe_load(file.read_text())
    if not isinstance(data, dict) or env_id not in data:
        raise ValueError(
            f"{file} has no entry for {env_id!r} (found {sorted(data) if isinstance(data, dict) else data!r})"
        )
    hp = dict(data[env_id])
    for key in ("policy_kwargs", "normalize"):
        if isinstance(hp.get(key), str):
            hp[key] = parse_expression(hp[key])
    if hp.get("normalize") is True:
        hp["normalize"] = {}
    return hp
