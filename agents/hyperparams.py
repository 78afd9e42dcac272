"""Hyperparameters in the format RL Baselines3 Zoo reads (``agents/hyperparams/<algo>.yml``).

A Zoo file maps an env id to SB3 keyword arguments plus Zoo's own keys (``n_envs``,
``n_timesteps``, ``policy``, ``normalize``); ``policy_kwargs`` and ``normalize`` may be Python
expression strings such as ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``. Zoo ``eval``s
them; we parse them with a small literal evaluator that knows ``dict``, literals and ``nn.<Module>``
and refuses anything else.

:func:`load_hyperparams` checks an entry against the algorithm before anything is built
(:func:`check_hyperparams`): every key must be an argument of the SB3 class (or of its policy,
inside ``policy_kwargs``; of ``VecNormalize``, inside ``normalize``) or one of Zoo's, and every
value of the type the signature annotates and in the range SB3 can train with. Without the
check, ``batch_size: "big"`` trains until the first gradient step and fails there with an error
that does not name the key (hours into a run), or, in a run shorter than ``learning_starts``,
never fails at all.
"""

from __future__ import annotations

import ast
import collections.abc
import difflib
import inspect
import math
import types
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "ENV_ID",
    "ZOO_KEYS",
    "HYPERPARAMS_DIR",
    "check_hyperparams",
    "hyperparams_entry",
    "load_hyperparams",
    "parse_expression",
]

ENV_ID = "QuadAttitudeFaultResidual-v0"
#: The tasks a hyperparameter file may have an entry for: the residual task, the learning task.
ENV_IDS = (ENV_ID, "QuadAttitudeFaultLearn-v0")
HYPERPARAMS_DIR = Path(__file__).with_name("hyperparams")
#: Zoo's keys that are not SB3 constructor arguments.
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize")
#: SB3 arguments that ``agents.residual.build_agent`` passes itself: never in a file.
SET_BY_TRAIN = {
    "env": "the residual env",
    "seed": "python -m train --seed",
    "device": "always cpu",
    "tensorboard_log": "the run folder's tb/",
    "verbose": "python -m train",
    "_init_setup_model": "SB3 itself",
}
#: Policy arguments the algorithm passes itself: never in ``policy_kwargs``.
SET_BY_ALGO = {
    "observation_space": "the env",
    "action_space": "the env",
    "lr_schedule": "learning_rate",
    "use_sde": "the top-level use_sde",
}
#: Buffer arguments the algorithm passes itself: never in ``*_buffer_kwargs``.
BUFFER_SET_BY_ALGO = ("buffer_size", "observation_space", "action_space", "device", "n_envs",
                      "optimize_memory_usage", "gamma", "gae_lambda")  # fmt: skip


def _positive(v: float) -> bool:
    return v > 0


def _at_least(low: float) -> Callable[[float], bool]:
    return lambda v: v >= low


def _unit(v: float) -> bool:
    return 0 <= v <= 1


#: Ranges SB3 does not check at construction (a bad value fails, or trains nothing, much later).
RANGES: dict[str, tuple[str, Callable[[float], bool]]] = {
    "n_envs": (">= 1", _at_least(1)),
    "n_timesteps": (">= 1", _at_least(1)),
    "learning_rate": ("> 0", _positive),
    "n_steps": (">= 1", _at_least(1)),
    "batch_size": (">= 1", _at_least(1)),
    "n_epochs": (">= 1", _at_least(1)),
    "buffer_size": (">= 1", _at_least(1)),
    "learning_starts": (">= 0", _at_least(0)),
    "gradient_steps": (">= -1 (-1: one per env step collected)", _at_least(-1)),
    "target_update_interval": (">= 1", _at_least(1)),
    "stats_window_size": (">= 1", _at_least(1)),
    "gamma": ("in [0, 1]", _unit),
    "gae_lambda": ("in [0, 1]", _unit),
    "tau": ("in [0, 1]", _unit),
    "clip_range": ("> 0", _positive),
    "clip_range_vf": ("> 0", _positive),
    "target_kl": ("> 0", _positive),
    "max_grad_norm": ("> 0", _positive),
    "vf_coef": (">= 0", _at_least(0)),
    "n_critics": (">= 1", _at_least(1)),
    "caps_temporal": (">= 0 (0: off)", _at_least(0)),
    "caps_spatial": (">= 0 (0: off)", _at_least(0)),
    "caps_sigma": (">= 0", _at_least(0)),
    # VecNormalize (normalize)
    "clip_obs": ("> 0", _positive),
    "clip_reward": ("> 0", _positive),
    "epsilon": ("> 0", _positive),
}
#: Values that may be infinite (no clipping).
MAY_BE_INFINITE = ("max_grad_norm", "clip_obs", "clip_reward")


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

    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as e:
        raise ValueError(f"{text!r} is not a Python expression ({e.msg}); write dict(key=value, ...)") from None
    return ev(tree.body)


def load_hyperparams(algo: str, path: str | Path | None = None, env_id: str | None = None) -> dict[str, Any]:
    """The entry for ``env_id`` in a Zoo hyperparameter file, expression strings parsed and every
    key and value checked against ``algo`` (:func:`check_hyperparams`).

    ``path`` defaults to ``agents/hyperparams/<algo>.yml``; ``env_id`` to the file's entry for
    one of ``ENV_IDS`` (the residual task, or the learning task ``QuadAttitudeFaultLearn-v0``).
    """
    file = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    if not file.is_file():
        what = "a folder, not" if file.is_dir() else "no"
        raise FileNotFoundError(
            f"{file} is {what} a hyperparameter file (shipped: {sorted(p.name for p in HYPERPARAMS_DIR.glob('*.yml'))})"
        )
    try:
        data = yaml.safe_load(file.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise ValueError(f"hyperparameter file {file} is not valid YAML: {e}") from None
    if env_id is None and isinstance(data, dict):
        env_id = next((e for e in ENV_IDS if e in data), ENV_ID)
    if not isinstance(data, dict) or env_id not in data:
        raise ValueError(
            f"{file} has no entry for {env_id!r} (found {sorted(map(str, data)) if isinstance(data, dict) else data!r})"
        )
    return hyperparams_entry(algo, data[env_id], f"hyperparameter file {file}")


def hyperparams_entry(algo: str, entry: Any, where: str) -> dict[str, Any]:
    """A Zoo entry (a mapping from a file, maybe with a sweep's overrides) with its expression
    strings parsed and checked against ``algo``; ``where`` names it in errors."""
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: the entry for {ENV_ID!r} must be a mapping of hyperparameters, got {entry!r}")
    hp = dict(entry)
    for key in ("policy_kwargs", "normalize"):
        if isinstance(hp.get(key), str):
            try:
                hp[key] = parse_expression(hp[key])
            except ValueError as e:
                raise ValueError(f"{where}: {key}: {e}") from None
    if hp.get("normalize") is True:
        hp["normalize"] = {}
    return check_hyperparams(algo, hp, where)


# ------------------------------------------------------------------------------------------------
# The check


class _RefusedError(ValueError):
    """A value that does not fit an annotation."""


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _describe(ann: Any) -> str:
    """An annotation as words a hyperparameter file's author reads."""
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin in (typing.Union, types.UnionType):
        words = [_describe(a) for a in args if a is not type(None)]
        words = list(dict.fromkeys(w for w in words if w)) + (["null"] if type(None) in args else [])
        return ", ".join(words[:-1]) + f" or {words[-1]}" if len(words) > 1 else "".join(words)
    if ann is int:
        return "an integer"
    if ann is float:
        return "a number"
    if ann is bool:
        return "true or false"
    if ann is str:
        return "a string"
    if ann is type(None):
        return "null"
    if origin is collections.abc.Callable:
        return ""  # a schedule: not written in a file (a number is its constant)
    if origin is tuple:
        return "[" + ", ".join(_describe(a) for a in args) + "]"
    if origin is list:
        return f"a list of {_describe(args[0]).removeprefix('an ').removeprefix('a ')}s" if args else "a list"
    if origin is dict:
        return "a mapping"
    if origin is type:
        base = args[0] if args else object
        return f"a {getattr(base, '__name__', base)} class" + (" (nn.<Name>)" if _is_module(base) else "")
    return f"an object of class {getattr(ann, '__name__', ann)} (not possible in a hyperparameter file)"


def _is_module(cls: Any) -> bool:
    from torch import nn

    return isinstance(cls, type) and issubclass(cls, nn.Module)


def _conform(value: Any, ann: Any) -> Any:
    """``value`` as ``ann`` wants it (an integral float as an int, a list as a tuple, an nn.Module
    named by a string as its class), or :class:`_RefusedError`."""
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if ann is inspect.Parameter.empty or ann is Any or isinstance(ann, (str, typing.ForwardRef)):
        return value  # nothing to check against
    if origin in (typing.Union, types.UnionType):
        for arg in sorted(args, key=lambda a: a is float):  # an int stays an int where int is allowed
            try:
                return _conform(value, arg)
            except _RefusedError:
                pass
        raise _RefusedError
    if ann is type(None):
        if value is None:
            return None
        raise _RefusedError
    if ann is bool:
        if isinstance(value, bool):
            return value
        raise _RefusedError
    if ann is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and math.isfinite(value) and value == int(value):
            return int(value)  # YAML's 1e5 (!!float): SB3 needs an int (array shapes, range)
        raise _RefusedError
    if ann is float:
        if _is_number(value):
            return value
        raise _RefusedError
    if ann is str:
        if isinstance(value, str):
            return value
        raise _RefusedError
    if origin is collections.abc.Callable:
        raise _RefusedError
    if origin is tuple:
        if isinstance(value, (list, tuple)) and len(value) == len(args):
            return tuple(_conform(v, a) for v, a in zip(value, args))
        raise _RefusedError
    if origin is list:
        if isinstance(value, list):
            return [_conform(v, args[0]) for v in value] if args else value
        raise _RefusedError
    if origin is dict:
        if isinstance(value, dict) and all(isinstance(k, str) for k in value):
            return value
        raise _RefusedError
    if origin is type:
        base = args[0] if args else object
        if isinstance(value, str) and _is_module(base):  # a name, as a YAML mapping gives it
            from torch import nn

            value = getattr(nn, value.removeprefix("nn."), None)
        if isinstance(value, type) and (not isinstance(base, type) or issubclass(value, base)):
            return value
        raise _RefusedError
    if isinstance(ann, type):
        if isinstance(value, ann):
            return value
        raise _RefusedError
    return value  # an annotation this check does not know: SB3 decides


def _signature(cls: Any) -> dict[str, Any]:
    """``cls.__init__``'s keyword arguments and their annotations, with its bases' where it
    passes ``**kwargs`` on (``ResidualSAC``: its own and SAC's)."""
    out: dict[str, Any] = {}
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        params = inspect.signature(klass.__init__).parameters.values()
        for p in params:
            if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                out.setdefault(p.name, p.annotation)
        if not any(p.kind == p.VAR_KEYWORD for p in params):
            break
    return out


def _check_mapping(
    values: dict[Any, Any],
    params: dict[str, Any],
    where: str,
    what: str,
    owner: str,
    exclude: dict[str, str],
    also: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Every key of ``values`` one of ``params`` (``owner``'s arguments and their annotations)
    and not one of ``exclude`` (set elsewhere: by what), every value of its annotated type and
    range; ``what`` prefixes the keys in errors (``policy_kwargs.``), ``also`` lists the keys
    valid beside them (checked elsewhere)."""
    valid = sorted(n for n in params if n not in exclude) + list(also)
    out: dict[str, Any] = {}
    for key, value in values.items():
        if not isinstance(key, str):
            raise ValueError(f"{where}: {what.rstrip('.') or 'the entry'} has the key {key!r}; keys are names "
                             f"(valid: {valid})")  # fmt: skip
        if key in exclude:
            raise ValueError(f"{where}: {what}{key} is set by {exclude[key]}, not by a hyperparameter file; remove it")
        if key not in params:
            close = difflib.get_close_matches(key, valid, n=1, cutoff=0.7)
            hint = f"did you mean {close[0]!r}? " if close else ""
            zoo = " nor a Zoo key" if also else ""
            raise ValueError(f"{where}: {what}{key} is not an argument of {owner}{zoo}; {hint}valid: {valid}")
        ann = params[key]
        try:
            out[key] = _conform(value, ann)
        except _RefusedError:
            hint = ""
            if isinstance(value, str) and _float_text(value):
                hint = f" (YAML reads {value} as a string: write {_dotted(value)}, with a dot, or !!float {value})"
            bounds = f" {RANGES[key][0]}" if key in RANGES else ""
            raise ValueError(f"{where}: {what}{key} = {value!r} must be {_describe(ann)}{bounds}{hint}") from None
        _check_range(key, out[key], where, what)
    return out


def _float_text(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _dotted(text: str) -> str:
    mantissa, _, exponent = text.lower().partition("e")
    return (mantissa if "." in mantissa else f"{mantissa}.0") + (f"e{exponent}" if exponent else "")


def _check_range(key: str, value: Any, where: str, what: str) -> None:
    if not _is_number(value):
        return
    if math.isnan(value) or (math.isinf(value) and key not in MAY_BE_INFINITE):
        raise ValueError(f"{where}: {what}{key} = {value!r} must be finite")
    if key in RANGES and not RANGES[key][1](value):
        raise ValueError(f"{where}: {what}{key} = {value!r} must be {RANGES[key][0]}")


def _net_arch(value: Any, heads: tuple[str, ...], where: str) -> None:
    layers = list(value.values()) if isinstance(value, dict) else [value]
    if isinstance(value, dict) and (unknown := set(value) - set(heads)):
        raise ValueError(f"{where}: policy_kwargs.net_arch has the keys {sorted(unknown)}; valid: {list(heads)}")
    for sizes in layers:
        if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in sizes):
            raise ValueError(f"{where}: policy_kwargs.net_arch = {value!r} must list layer sizes >= 1")


def _entropy(key: str, value: Any, where: str) -> None:
    """SAC's ``ent_coef`` ("auto", "auto_<initial value > 0>" or a number) and ``target_entropy``
    ("auto" or a number): SB3 reads the strings with ``float()`` when it sets the model up."""
    if not isinstance(value, str):
        return
    text = value
    if key == "ent_coef" and value.startswith("auto_"):
        text = value.removeprefix("auto_")
    elif value == "auto":
        return
    if not (_float_text(text) and math.isfinite(float(text)) and (text == value or float(text) > 0)):
        form = "'auto', 'auto_<initial value > 0>' or a number" if key == "ent_coef" else "'auto' or a number"
        raise ValueError(f"{where}: {key} = {value!r} must be {form}")


def check_hyperparams(algo: str, hp: dict[str, Any], where: str = "hyperparameters") -> dict[str, Any]:
    """``hp`` (Zoo keys and ``algo``'s SB3 arguments, expressions parsed) checked against the
    SB3 class's signature and its policy's, and returned as SB3 will get it: integral floats
    as ints, a ``train_freq`` list as a tuple, ``nn.<Name>`` strings as classes. Errors name
    ``where``, the key, the value and what it must be."""
    from stable_baselines3.common.buffers import ReplayBuffer, RolloutBuffer
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.residual import ALGOS

    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {sorted(ALGOS)}")
    cls = ALGOS[algo]
    owner = algo.upper()
    policy = hp.get("policy", "MlpPolicy")
    if not isinstance(policy, str) or policy not in cls.policy_aliases:
        raise ValueError(
            f"{where}: policy = {policy!r} is not a policy of {owner}; valid: {sorted(cls.policy_aliases)}"
        )
    zoo = _check_mapping({k: v for k, v in hp.items() if k in ("n_envs", "n_timesteps")},
                         {"n_envs": int, "n_timesteps": float}, where, "", "Zoo", {})  # fmt: skip
    if "policy" in hp:
        zoo["policy"] = policy
    if "normalize" in hp:
        norm = hp["normalize"]
        if isinstance(norm, dict):
            zoo["normalize"] = _check_mapping(norm, _signature(VecNormalize), where, "normalize.", "VecNormalize",
                                              {"venv": "the training env", "training": "python -m train"})  # fmt: skip
        elif isinstance(norm, bool):
            zoo["normalize"] = norm
        else:
            raise ValueError(f"{where}: normalize = {norm!r} must be true, false or a mapping of VecNormalize's "
                             "arguments ({'norm_obs': True, 'gamma': 0.99, ...})")  # fmt: skip
    sb3 = {k: v for k, v in hp.items() if k not in ZOO_KEYS}
    kwargs = _check_mapping(sb3, _signature(cls), where, "", owner, SET_BY_TRAIN, also=ZOO_KEYS)
    for key in ("ent_coef", "target_entropy"):
        if key in kwargs:
            _entropy(key, kwargs[key], where)
    freq = kwargs.get("train_freq")
    if isinstance(freq, tuple) and (freq[1] not in ("step", "episode") or freq[0] < 1):
        raise ValueError(f"{where}: train_freq = {list(freq)!r} must be [n >= 1, 'step' or 'episode']")
    if isinstance(freq, int) and freq < 1:
        raise ValueError(f"{where}: train_freq = {freq!r} must be >= 1")
    if kwargs.get("policy_kwargs") is not None:
        policy_cls = cls.policy_aliases[policy]
        params = _signature(policy_cls)
        pk = _check_mapping(kwargs["policy_kwargs"], params, where, "policy_kwargs.", f"{owner}'s {policy}",
                            SET_BY_ALGO)  # fmt: skip
        if pk.get("net_arch") is not None:
            _net_arch(pk["net_arch"], ("pi", "qf") if algo == "sac" else ("pi", "vf"), where)
        for part, exclude in (("optimizer", {"params": "the policy", "lr": "learning_rate"}),
                              ("features_extractor", {"observation_space": "the env"})):  # fmt: skip
            if pk.get(f"{part}_kwargs") is not None:
                target = (
                    pk.get(f"{part}_class")
                    or inspect.signature(policy_cls.__init__).parameters[f"{part}_class"].default
                )
                pk[f"{part}_kwargs"] = _check_mapping(pk[f"{part}_kwargs"], _signature(target), where,
                                                      f"policy_kwargs.{part}_kwargs.", target.__name__, exclude)  # fmt: skip
        kwargs["policy_kwargs"] = pk
    for key, default in (("replay_buffer_kwargs", ReplayBuffer), ("rollout_buffer_kwargs", RolloutBuffer)):
        if kwargs.get(key) is not None:
            buffer = kwargs.get(key.replace("_kwargs", "_class")) or default
            kwargs[key] = _check_mapping(kwargs[key], _signature(buffer), where, f"{key}.", buffer.__name__,
                                         dict.fromkeys(BUFFER_SET_BY_ALGO, owner))  # fmt: skip
    checked = {**zoo, **kwargs}
    return {k: checked[k] for k in hp}  # in the file's order
