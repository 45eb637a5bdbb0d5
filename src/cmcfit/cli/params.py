"""What the commands share: parameter types, options whose defaults are read from the owning
dataclass (:mod:`cmcfit.options`), and small printing helpers. Imports click and the standard
library only (``cmcfit --help`` loads no numerical library)."""

from __future__ import annotations

from pathlib import Path

import click

__all__ = [
    "DIRECTION",
    "FINITE",
    "MAP_HELP",
    "MAP_SPEC",
    "NON_NEGATIVE",
    "POSITIVE",
    "Direction",
    "FieldOption",
    "MapSpec",
    "Real",
    "build",
    "count",
    "echo_report",
    "field_option",
    "figures_option",
    "force_option",
    "map_option",
    "mb",
    "range_pair",
    "seed_option",
    "workers_option",
]


class Direction(click.ParamType):
    """A non-zero direction ``x,y,z`` → ndarray (3,)."""

    name = "X,Y,Z"

    def convert(self, value, param, ctx):
        import numpy as np

        if not isinstance(value, str):
            return value
        try:
            v = np.array([float(x) for x in value.split(",")])
        except ValueError:
            self.fail(f"expected three numbers x,y,z, got {value!r}", param, ctx)
        if v.shape != (3,) or not np.all(np.isfinite(v)) or not np.linalg.norm(v) > 0:
            self.fail(f"expected a non-zero direction x,y,z, got {value!r}", param, ctx)
        return v


class MapSpec(click.ParamType):
    """A ``--map`` value as :func:`cmcfit.io.resolve_map` takes it: ``H1=LABEL,...`` and
    ``preset:NAME`` stay strings, anything else is a protocol file path."""

    name = "H1=LABEL,...|preset:NAME|PROTOCOL.toml"

    def convert(self, value, param, ctx):
        if not isinstance(value, str):
            return value
        if value.strip().lower().startswith("preset:") or "=" in value:
            return value
        from cmcfit.names import PRESET_NAMES

        if value.strip().lower() in PRESET_NAMES and not Path(value).exists():
            self.fail(f"{value!r} is a preset: write --map preset:{value.strip().lower()}",
                      param, ctx)
        return Path(value)


class Real(click.ParamType):
    """A finite number in a range; the message names the flag (click adds it) and the range."""

    name = "NUMBER"

    def __init__(self, low: float | None = None, *, low_open: bool = False,
                 high: float | None = None, high_open: bool = False) -> None:
        self.low, self.low_open, self.high, self.high_open = low, low_open, high, high_open

    def _range(self) -> str:
        if self.low is not None and self.high is not None:
            return (f" in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}"
                    f"{')' if self.high_open else ']'}")
        if self.low is not None:
            return f" {'>' if self.low_open else '>='} {self.low:g}"
        if self.high is not None:
            return f" {'<' if self.high_open else '<='} {self.high:g}"
        return ""

    def convert(self, value, param, ctx):
        import math

        if isinstance(value, (int, float)) and not isinstance(value, bool):
            v = float(value)
        else:
            try:
                v = float(value)
            except (TypeError, ValueError):
                self.fail(f"expected a finite number{self._range()}, got {value!r}", param, ctx)
        ok = math.isfinite(v)
        if ok and self.low is not None:
            ok = v > self.low if self.low_open else v >= self.low
        if ok and self.high is not None:
            ok = v < self.high if self.high_open else v <= self.high
        if not ok:
            self.fail(f"expected a finite number{self._range()}, got {value!r}", param, ctx)
        return v


DIRECTION = Direction()
MAP_SPEC = MapSpec()
POSITIVE = Real(0, low_open=True)
NON_NEGATIVE = Real(0)
FINITE = Real()

def _map_help() -> str:
    from cmcfit.names import PRESET_NAMES

    presets = ", ".join(f"preset:{n}" for n in PRESET_NAMES)
    return ("File labels of H1, H2, H3, T1, T2, T3 (LABEL#k picks the k-th of a repeated "
            f"label), a built-in preset ({presets}) or a TOML marker-protocol file.")


MAP_HELP = _map_help()

#: Where the options' defaults live: dataclass → its module (imported when a default is needed,
#: so that ``cmcfit --help`` does not load numpy).
OPTION_CLASSES = {
    "Weights": "cmcfit.options",
    "ConditioningOptions": "cmcfit.options",
    "PhantomOptions": "cmcfit.options",
    "SearchOptions": "cmcfit.options",
    "Admissible": "cmcfit.options",
    "BootstrapOptions": "cmcfit.options",
    "DemoOptions": "cmcfit.options",
    "Ranges": "cmcfit.options",
    "SensitivityOptions": "cmcfit.options",
}


def field_default(cls_name: str, field_name: str):
    import dataclasses
    import importlib

    cls = getattr(importlib.import_module(OPTION_CLASSES[cls_name]), cls_name)
    return {f.name: f.default for f in dataclasses.fields(cls)}[field_name]


class FieldOption(click.Option):
    """An option whose default is the default of a dataclass field (one source of truth)."""

    def __init__(self, *args, field: tuple[str, str], shown=None, **kwargs) -> None:
        self._field = field
        self._shown = shown  # the field's default as the option spells it (e.g. True → "on")
        kwargs.setdefault("show_default", True)
        super().__init__(*args, **kwargs)

    def _resolve(self) -> None:
        value = field_default(*self._field)
        self.default = self._shown(value) if self._shown is not None else value

    def get_default(self, ctx, call=True):
        self._resolve()
        return super().get_default(ctx, call=call)

    def get_help_record(self, ctx):
        self._resolve()
        return super().get_help_record(ctx)


def field_option(*decls: str, field: tuple[str, str], **kwargs):
    return click.option(*decls, cls=FieldOption, field=field, **kwargs)


def build(cls, options: dict[str, str], **values):
    """``cls(**values)``; a ValueError names the option that holds the bad value."""
    try:
        return cls(**values)
    except ValueError as exc:
        message = str(exc)
        hint = next((opt for name, opt in options.items() if f"`{name}`" in message), None)
        for name, opt in options.items():  # the flag, not the Python parameter
            message = message.replace(f"`{name}`", opt)
        raise click.BadParameter(message, param_hint=hint) from None


def map_option(f):
    return click.option("--map", "map_", type=MAP_SPEC, default=None, help=MAP_HELP,
                        metavar="H1=LABEL,...|preset:NAME|PROTOCOL.toml")(f)


def seed_option(f):
    return click.option("--seed", type=int, default=0, show_default=True)(f)


def workers_option(f):
    return click.option("--workers", type=click.IntRange(min=1), default=None,
                        help="Processes of the local pool (default: all cores).")(f)


def force_option(f):
    return click.option("--force", is_flag=True,
                        help="Replace outputs that exist although cmcfit did not write them "
                             "(refused otherwise; cmcfit's own outputs are always replaced).")(f)


def figures_option(f):
    return click.option("--figures/--no-figures", default=True, show_default=True,
                        help="Also write the static figures (PNG, SVG).")(f)


def mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


def count(n: int, noun: str) -> str:
    from cmcfit.summary import count

    return count(n, noun)


def echo_report(files) -> None:
    click.echo(f"wrote {files.page} ({mb(files.page_bytes)}) and {files.plotly_js.name} "
               f"({mb(files.plotly_js.stat().st_size)}) beside it; open the page in a browser "
               "(it works offline)")
    if files.figures:
        click.echo(f"  {len(files.figures)} figures (PNG and SVG) in "
                   f"{files.page.parent / 'figures'}")
    click.echo(f"  {mb(files.total_bytes)} in all, in {files.elapsed_s:.1f} s")


def shown_pair(pair) -> str:
    """A (low, high) default as ``LO,HI`` (the form :func:`range_pair` reads)."""
    return ",".join(f"{v:g}" for v in pair)


def range_pair(ctx, param, value):
    """``LO,HI`` → (float, float) with LO < HI (a sensitivity range)."""
    try:
        lo, hi = (float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected LO,HI (two numbers), got {value!r}") from None
    if not lo < hi:
        raise click.BadParameter(f"expected LO < HI, got {value!r}")
    return (lo, hi)
