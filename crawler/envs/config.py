"""`EnvConfig`: a crawler environment's settings as a JSON-able dataclass, the same fields as `CrawlerEnv`'s
arguments (minus rendering), with the help text and defaults the CLI shows.
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from crawler.envs.crawler_env import CrawlerEnv
from crawler.envs.physics import default_xml_file

# CrawlerEnv arguments that say how to draw, not what the robot is: not part of a run's identity.
RENDER_ARGUMENTS = ("render_mode", "width", "height")


@dataclass
class EnvConfig:
    """The environment a run uses; `make()` builds it (and `CrawlerEnv` checks every value)."""

    xml_file: str | None = field(
        default=None, metadata={"help": "MJCF model file (default: the packaged crawler)", "flag": "--xml"}
    )
    arm_buckets: int = field(default=9, metadata={"help": "number of arm angle buckets (≥ 2)"})
    hand_buckets: int = field(default=13, metadata={"help": "number of hand angle buckets (≥ 2)"})
    arm_range: tuple[float, float] = field(
        default=(-30.0, 30.0), metadata={"help": "arm angles of the first and last bucket, degrees"}
    )
    hand_range: tuple[float, float] = field(
        default=(-150.0, 0.0), metadata={"help": "hand angles of the first and last bucket, degrees"}
    )
    control_period: float = field(default=0.3, metadata={"help": "minimum simulated seconds per decision"})
    settle_limit: float = field(default=1.0, metadata={"help": "maximum simulated seconds per decision"})
    rest_speed: float = field(default=0.02, metadata={"help": "joint speed below which the robot is at rest"})
    friction_scale: float = field(default=1.0, metadata={"help": "multiplies all friction coefficients"})
    mass_scale: float = field(default=1.0, metadata={"help": "multiplies all masses and inertias"})

    def __post_init__(self) -> None:
        # JSON gives the ranges back as lists; keep one form so configs compare equal.
        for name in ("arm_range", "hand_range"):
            value = getattr(self, name)
            if isinstance(value, list):
                setattr(self, name, tuple(value))

    def make(self, **render: Any) -> CrawlerEnv:
        """A new `CrawlerEnv` with these settings; `render` takes render_mode, width and height."""
        return CrawlerEnv(**self.arguments(), **render)

    def arguments(self) -> dict[str, Any]:
        """The settings as `CrawlerEnv` keyword arguments."""
        return dataclasses.asdict(self)

    @classmethod
    def of(cls, env: CrawlerEnv) -> EnvConfig:
        """The settings `env` was made with (the packaged model stays `None`, so the config stays portable)."""
        xml_file = Path(env.physics.xml_file).resolve()
        return cls(
            xml_file=None if xml_file == default_xml_file().resolve() else str(xml_file),
            **{name: getattr(env, name) for name in _ENV_ATTRIBUTES},
        )


def signature_mismatches() -> list[str]:
    """Where `EnvConfig` and `CrawlerEnv.__init__` disagree (names or defaults); empty when they match."""
    parameters = {
        name: parameter.default
        for name, parameter in inspect.signature(CrawlerEnv.__init__).parameters.items()
        if name != "self" and name not in RENDER_ARGUMENTS
    }
    fields = {f.name: f.default for f in dataclasses.fields(EnvConfig)}
    problems = [f"CrawlerEnv argument {name} has no EnvConfig field" for name in parameters.keys() - fields.keys()]
    problems += [f"EnvConfig field {name} is no CrawlerEnv argument" for name in fields.keys() - parameters.keys()]
    problems += [
        f"{name}: EnvConfig default {fields[name]!r} != CrawlerEnv default {parameters[name]!r}"
        for name in parameters.keys() & fields.keys()
        if fields[name] != parameters[name]
    ]
    return problems


# Every field but the model file is kept by CrawlerEnv under its own name.
_ENV_ATTRIBUTES = tuple(f.name for f in dataclasses.fields(EnvConfig) if f.name != "xml_file")
