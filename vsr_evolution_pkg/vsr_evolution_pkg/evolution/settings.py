"""The settings of an episode and of an evolutionary run: names, types, defaults and checks.

One table for every front end of a run: ``vsr evolve``'s flags and ``--config`` files, a run's
``config.yaml``, and the evolution node's parameters all name the same settings (the flag names,
``-`` or ``_``) and are checked here, so a value means the same wherever it is given. Light on
purpose: importing this module imports no simulator (the CLI reads it on every start).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.fidelity import BODY_MODELS, FIDELITIES, SPRING_MODELS
from vsr_sim_pkg.fidelity import DEFAULT as DEFAULT_FIDELITY
from vsr_sim_pkg.java_random import SEED_MAX
from vsr_sim_pkg.typed_values import describe_allowed, is_allowed

#: The episode settings and their defaults (the names of the CLI's episode flags, with ``_``).
EPISODE_DEFAULTS: dict[str, Any] = {
    "morphology": "biped-4x3",
    "sensors": "spined-touch-sighted",
    "terrain": "flat",
    "duration": 60.0,
    "controller": "centralized",
    "layers": 1,
    "nc": 2,
    "signal_update": "delayed",
    "fidelity": DEFAULT_FIDELITY,
    "genome": None,
    "prune": None,
    "t_prune": 20.0,
    "t_start": 20.0,
    "record": None,
    "seed": 0,
}


@dataclass(frozen=True)
class Setting:
    """One setting of a run: its type, default, lower bound and meaning.

    ``kind`` is ``int``, ``float`` or ``str`` (an ``int`` value is taken for a ``float``);
    ``minimum`` bounds numbers from below (``open`` excludes it), ``maximum`` from above;
    ``choices`` lists the allowed strings; a ``default`` of None means "not set" (the setting is
    optional).
    """

    kind: type
    default: Any
    help: str
    minimum: float | None = None
    open: bool = False
    choices: tuple[str, ...] = ()
    maximum: float | None = None

    def allowed(self) -> str:
        """What is allowed, in words (for error messages)."""
        return describe_allowed(self.kind, self.minimum, self.maximum, exclusive_min=self.open,
                                choices=self.choices)  # fmt: skip

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` (not None) is allowed."""
        return is_allowed(self.kind, value, self.minimum, self.maximum, exclusive_min=self.open,
                          choices=self.choices)  # fmt: skip


_E = EPISODE_DEFAULTS
#: Every setting of an evolutionary run (``vsr evolve``; the evolution node's parameters).
RUN_SETTINGS: dict[str, Setting] = {
    "morphology": Setting(str, _E["morphology"], "robot shape, e.g. biped-4x3, worm-5x2"),
    "sensors": Setting(
        str,
        None,
        "sensor configuration of the voxels; default: "
        f"{_E['sensors']}, uniform for homo-distributed",
    ),
    "terrain": Setting(str, "hilly-1-10-rnd", "terrain of the fitness episodes"),
    "duration": Setting(float, _E["duration"], "episode length t_f, s", 0.0, open=True),
    "controller": Setting(
        str, _E["controller"], "architecture: centralized, homo-distributed or hetero-distributed"
    ),
    "layers": Setting(int, _E["layers"], "hidden layers of the MLP(s)", 0),
    "nc": Setting(int, _E["nc"], "communication channels per side (distributed)", 0),
    "signal_update": Setting(
        str,
        _E["signal_update"],
        "distributed controllers' channel update",
        choices=("delayed", "in-place"),
    ),
    "fidelity": Setting(
        str,
        _E["fidelity"],
        "profile of the switches where the paper's code differs from its text",
        choices=FIDELITIES,
    ),
    "substeps": Setting(
        int,
        None,
        "physics substeps per 1/60 s control step; default: the springs' own, 2 explicit, 1 soft"
        " (32 converges the reference gaits, at about 10x the cost)",
        1,
    ),
    "springs": Setting(
        str,
        None,
        "the voxels' springs; default: the fidelity profile's (described: explicit, 2d-vsr-sim: "
        "soft)",
        choices=SPRING_MODELS,
    ),
    "bodies": Setting(
        str,
        None,
        "the corner squares as bodies (squares: soft or dyn4j springs); default: vertices",
        choices=BODY_MODELS,
    ),
    "prune": Setting(str, None, "pruning CRITERION:RATE[:SCOPE] at t_prune, or none"),
    "t_prune": Setting(float, _E["t_prune"], "pruning time t_p, s", 0.0),
    "t_start": Setting(float, _E["t_start"], "start of the fitness window t_i, s", 0.0),
    "seed": Setting(int, _E["seed"], "seed of the run", 0, maximum=SEED_MAX),
    "pop": Setting(int, 48, "population size n_pop", 4),
    "sigma": Setting(float, 0.35, "standard deviation of the mutation", 0.0, open=True),
    "gens": Setting(int, None, "generations after the initial one (default 416)", 0),
    "evals": Setting(int, None, "evaluation budget instead of gens", 1),
    "out": Setting(str, None, "run directory"),
}


def setting_name(key: object) -> str:
    """The setting a key names: flag spelling (``t-start``) or setting spelling (``t_start``)."""
    return str(key).replace("-", "_")


def as_flag(name: str) -> str:
    """A setting's name as the CLI spells it (``t_start`` -> ``--t-start``)."""
    return "--" + name.replace("_", "-")


def as_parameters(text: str) -> str:
    """``text`` with the flags of run settings spelled as the evolution node's parameters
    (``--t-prune 80`` -> ``t_prune 80``): the core's refusals name the CLI's flags, and a ROS
    user who set ``t_prune`` should not be told of a ``--t-prune`` the node has none of. Other
    flags (``--resume``) are left as they are."""

    def spelled(match: re.Match[str]) -> str:
        name = setting_name(match.group(1))
        return name if name in RUN_SETTINGS else match.group(0)

    return re.sub(r"(?<![\w-])--([a-z][a-z0-9-]*)", spelled, text)


def check_setting(name: str, value: Any, where: str = "", spell: Callable[[str], str] = str) -> Any:
    """``value`` as setting ``name`` takes it, or a :class:`VsrInputError` naming the setting
    (spelled by ``spell``, e.g. :func:`as_flag`) and ``where`` it was given."""
    at = f" in {where}" if where else ""
    if name not in RUN_SETTINGS:
        raise VsrInputError(
            f"unknown key {spell(name)!r}{at}: allowed are "
            + ", ".join(spell(n) for n in RUN_SETTINGS)
        )
    setting = RUN_SETTINGS[name]
    if value is None:
        return None
    if isinstance(value, dict | list | tuple):
        raise VsrInputError(f"{spell(name)}{at} must be a single value: got {value!r}")
    bad = VsrInputError(
        f"bad {spell(name)} {value!r}{at} ({setting.help}): allowed is {setting.allowed()}"
    )
    if not setting.accepts(value):
        raise bad
    return setting.kind(value) if setting.kind in (int, float) else value


def check_settings(
    settings: Mapping[Any, Any], where: str = "", spell: Callable[[str], str] = str
) -> dict[str, Any]:
    """Every key and value of ``settings`` checked; keys in setting spelling."""
    return {
        setting_name(k): check_setting(setting_name(k), v, where, spell)
        for k, v in settings.items()
    }


def read_settings(path: str | Path, where: str | None = None) -> dict[str, Any]:
    """The checked settings of a YAML mapping file (e.g. a run's config.yaml)."""
    from vsr_sim_pkg.files import load_yaml

    where = where or repr(str(path))
    try:
        data = load_yaml(path, "config")
    except OSError as exc:
        raise VsrInputError(f"cannot read {where}: {exc.strerror}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise VsrInputError(f"{where} must be a YAML mapping of setting names to values")
    return check_settings(data, where)


def merge_settings(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``over``'s values on top; a budget in ``over`` replaces ``base``'s whole."""
    merged = dict(base)
    if over.get("gens") is not None or over.get("evals") is not None:
        merged.pop("gens", None)
        merged.pop("evals", None)
    return merged | {k: v for k, v in over.items() if v is not None}
