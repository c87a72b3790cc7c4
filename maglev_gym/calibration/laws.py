"""Fit a magnetic law to tables of the force and of the measured inductance against the gap.

The plant's law gives two things from one function ``L(z)`` (the co-energy ``L(z) i^2 / 2``,
seed 000 eqs. 17-19): the inductance the winding shows, ``dlambda/di = L(z)``, and the force
per ampere squared, ``F(z, 1) = L'(z) / 2``. A force table and an inductance table of the same
rig therefore test the law twice. :func:`fit_law` fits the law's fields to either or both
(``scipy.optimize.least_squares`` through :func:`.identify.solve`, the same machinery as the
log fit, the law evaluated by the compiled model through :func:`.simulate.law_values`):

    r_force = (|F(z_k, 1)| / f_k - 1) / sqrt(n_force)
    r_L     = sqrt(w) (L(z_k) - L_k) / (std(L) sqrt(n_L))

(the force's relative error, over a table that spans a factor of tens; the inductance's error
against the table's own spread, since its constant part says nothing about the force and
its variation with the gap is what the force depends on; each table's mean square weighted
equally, the inductance table times ``w``). :func:`table_errors` scores a parameter set on both tables: the RMS relative force
error, the RMS inductance error [H], the inductance at the face and the mean slope ``dL/dz``
over the table against the measured ones. :func:`tradeoff` refits over a range of weights
``w``: how far one law can match both.

Table files are CSV with a header line naming two columns: ``gap`` [m] and ``force_per_A2``
[N/A^2] (the attracting force's magnitude per ampere squared), or ``gap`` and ``inductance``
[H]; lines starting with ``#`` are comments (the data's source).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..outputs import file_figure, json_text, markdown_cell
from ..physics import PlantParams
from ..physics.preset_file import LAW_CLASSES
from . import identify
from .fit import LAW_UNITS
from .identify import Problem, Solution
from .logs import LogError
from .simulate import law_values

__all__ = ["LawTable", "LawFit", "read_table", "fit_law", "law_name", "table_errors", "tradeoff", "summary", "write_law_report"]

TABLE_COLUMNS = {"force": "force_per_A2", "inductance": "inductance"}


@dataclass(frozen=True)
class LawTable:
    """A table of the law against the gap: ``kind`` ``"force"`` (``values`` the force's
    magnitude per A^2 [N/A^2]) or ``"inductance"`` (``values`` [H])."""

    kind: str
    gap: np.ndarray
    values: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        if self.kind not in TABLE_COLUMNS:
            raise ValueError(f"table kind must be one of {list(TABLE_COLUMNS)}, got {self.kind!r}")
        gap = np.asarray(self.gap, dtype=float)
        values = np.asarray(self.values, dtype=float)
        if gap.ndim != 1 or gap.shape != values.shape or gap.size < 2:
            raise ValueError(f"{self.kind} table: gap and values must be 1-D of one length >= 2, got {gap.shape} and {values.shape}")
        if not (np.all(np.isfinite(gap)) and np.all(np.isfinite(values))):
            raise ValueError(f"{self.kind} table: every value must be finite")
        if np.any(gap < 0) or np.any(values <= 0):
            raise ValueError(f"{self.kind} table: gaps must be >= 0 m and values > 0")
        object.__setattr__(self, "gap", gap)
        object.__setattr__(self, "values", values)


def read_table(path: str | os.PathLike[str], kind: str) -> LawTable:
    """Read a ``gap, force_per_A2`` or ``gap, inductance`` CSV (module docstring)."""
    where = f"{kind} table {str(path)!r}"
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except OSError as err:
        raise LogError(f"{where} cannot be read: {err.strerror}") from None
    comments = [ln[1:].strip() for ln in lines if ln.strip().startswith("#")]
    rows = [ln.strip() for ln in lines if ln.strip() and not ln.strip().startswith("#")]
    want = ["gap", TABLE_COLUMNS[kind]]
    if not rows or [c.strip() for c in rows[0].split(",")] != want:
        raise LogError(f"{where}: the first line after the comments must be the header {','.join(want)}")
    gap, values = [], []
    for k, row in enumerate(rows[1:], start=2):
        parts = [c.strip() for c in row.split(",")]
        try:
            z, v = (float(c) for c in parts)
        except ValueError:
            raise LogError(f"{where}: data row {k} {row!r} is not two numbers") from None
        gap.append(z)
        values.append(v)
    try:
        return LawTable(kind, np.array(gap), np.array(values), " ".join(comments))
    except ValueError as err:
        raise LogError(f"{where}: {err}") from None


def table_errors(params: PlantParams, force: LawTable | None, inductance: LawTable | None) -> dict[str, float]:
    """How ``params``' law does on the tables (module docstring)."""
    out: dict[str, float] = {}
    if force is not None:
        _, F1 = law_values(params, force.gap)
        out["force_rms_relative"] = float(np.sqrt(np.mean((np.abs(F1) / force.values - 1.0) ** 2)))
    if inductance is not None:
        z, L_meas = inductance.gap, inductance.values
        L, _ = law_values(params, z)
        span = z.max() - z.min()
        out["inductance_rms"] = float(np.sqrt(np.mean((L - L_meas) ** 2)))
        out["inductance_at_face"] = float(law_values(params, np.array([0.0]))[0][0])
        out["measured_inductance_at_face"] = float(L_meas[np.argmin(z)])
        out["mean_dLdz"] = float((L[np.argmin(z)] - L[np.argmax(z)]) / span)
        out["measured_mean_dLdz"] = float((L_meas[np.argmin(z)] - L_meas[np.argmax(z)]) / span)
    return out


@dataclass
class LawFit:
    """What :func:`fit_law` found."""

    base: PlantParams
    params: PlantParams
    solution: Solution
    force: LawTable | None
    inductance: LawTable | None
    inductance_weight: float
    errors: dict[str, dict[str, float]] = field(default_factory=dict)  #: "base", "fit", and the one-table fits
    curve: list[dict[str, float]] = field(default_factory=list)  #: the trade-off over weights

    @property
    def better_on_both(self) -> bool:
        """Whether the fit beats the base on both tables (lower force error and lower
        inductance error; a table not given does not count)."""
        b, f = self.errors["base"], self.errors["fit"]
        keys = [k for k in ("force_rms_relative", "inductance_rms") if k in f]
        return all(f[k] < b[k] * (1 - 1e-9) for k in keys)

    def fit_record(self, command: str = "") -> dict[str, Any]:
        return {
            "law": law_name(self.params),
            "tables": {t.kind: t.source for t in (self.force, self.inductance) if t is not None},
            "inductance_weight": self.inductance_weight,
            "parameters": {k: e.as_dict() for k, e in self.solution.estimates.items()},
            "errors": self.errors,
            "better_on_both_than_base": self.better_on_both,
            "command": command,
        }


def law_name(p: PlantParams) -> str:
    """The name of ``p``'s magnetic law (a key of ``LAW_CLASSES``)."""
    return next(n for n, c in LAW_CLASSES.items() if isinstance(p.magnetics, c))


def _with_law(base: PlantParams, law: str, values: Mapping[str, float], name: str) -> PlantParams:
    cls = LAW_CLASSES[law]
    fields = [f.name for f in dataclasses.fields(cls)]
    return dataclasses.replace(base, name=name, magnetics=cls(**{k: float(values[k]) for k in fields}))


def _start(base: PlantParams, law: str) -> dict[str, float]:
    cls = LAW_CLASSES[law]
    if isinstance(base.magnetics, cls):
        return {f.name: float(getattr(base.magnetics, f.name)) for f in dataclasses.fields(cls)}
    raise ValueError(f"fit_law starts from the base preset's law; the base has {law_name(base)!r}, not {law!r}")


def fit_law(base: PlantParams, law: str, *, force: LawTable | None = None, inductance: LawTable | None = None,
            inductance_weight: float = 1.0, fixed: Mapping[str, float] | None = None, name: str | None = None,
            weights: Sequence[float] = (0.0, 0.1, 0.3, 1.0, 3.0, 10.0, 100.0)) -> LawFit:
    """Fit ``law``'s fields to the tables, the rest of ``base`` kept (module docstring).

    ``fixed`` holds law fields at values; ``weights`` are the inductance weights of the
    trade-off curve (computed only when both tables are given).
    """
    if force is None and inductance is None:
        raise ValueError("fit_law needs a force table, an inductance table or both")
    if law not in LAW_CLASSES:
        raise ValueError(f"unknown law {law!r}; valid: {list(LAW_CLASSES)}")
    if not (math.isfinite(inductance_weight) and inductance_weight >= 0):
        raise ValueError(f"inductance_weight must be >= 0, got {inductance_weight!r}")
    name = name or f"{base.name}-refit"
    start = _start(base, law)
    fixed = dict(fixed or {})
    unknown = sorted(set(fixed) - set(start))
    if unknown:
        raise ValueError(f"fixed: unknown field(s) {unknown} of the {law} law; valid: {list(start)}")
    sol = _solve(base, law, start, fixed, force, inductance, inductance_weight, profile=True)
    params = _with_law(base, law, sol.values, name)
    errors = {"base": table_errors(base, force, inductance), "fit": table_errors(params, force, inductance)}
    if force is not None and inductance is not None:
        for label, w_f, w_L in (("force only", 1.0, 0.0), ("inductance only", 0.0, 1.0)):
            one = _solve(base, law, start, fixed, force if w_f else None, inductance if w_L else None, 1.0, profile=False)
            errors[label] = table_errors(_with_law(base, law, one.values, name), force, inductance)
    result = LawFit(base, params, sol, force, inductance, inductance_weight, errors)
    if force is not None and inductance is not None:
        result.curve = tradeoff(base, law, force, inductance, weights, fixed)
    return result


def _solve(base: PlantParams, law: str, start: Mapping[str, float], fixed: Mapping[str, float], force: LawTable | None,
           inductance: LawTable | None, weight: float, profile: bool) -> Solution:
    names = list(start)
    segments = [t.gap.size for t in (force, inductance) if t is not None]
    spread = float(np.std(inductance.values)) if inductance is not None else 1.0

    def residual(values: dict[str, float]) -> np.ndarray:
        p = _with_law(base, law, values, base.name)
        out = []
        if force is not None:
            _, F1 = law_values(p, force.gap)
            out.append((np.abs(F1) / force.values - 1.0) / math.sqrt(force.gap.size))
        if inductance is not None:
            L, _ = law_values(p, inductance.gap)
            out.append(math.sqrt(weight) * (L - inductance.values) / (spread * math.sqrt(inductance.gap.size)))
        return np.concatenate(out)

    problem = Problem(names=names, start=dict(start), fixed={k: fixed[k] for k in names if k in fixed}, residual=residual,
                      segments=lambda: segments, scale={k: abs(v) for k, v in start.items()},
                      lower={k: 1e-12 for k in names}, units={k: LAW_UNITS.get(k, "") for k in names})
    return identify.solve(problem, profile=profile)


def tradeoff(base: PlantParams, law: str, force: LawTable, inductance: LawTable, weights: Sequence[float],
             fixed: Mapping[str, float] | None = None) -> list[dict[str, float]]:
    """The fit's errors on both tables for each inductance weight (module docstring)."""
    start = _start(base, law)
    out = []
    for w in weights:
        sol = _solve(base, law, start, dict(fixed or {}), force, inductance if w > 0 else None, w, profile=False)
        p = _with_law(base, law, sol.values, base.name)
        out.append({"weight": float(w), **table_errors(p, force, inductance), **{k: float(v) for k, v in sol.values.items()}})
    return out


def summary(result: LawFit) -> str:
    """A text table of the values and errors of a :func:`fit_law` result."""
    lines = ["| parameter | base | fit | 95 % interval | unit | status |", "|---|---|---|---|---|---|"]
    for k, e in result.solution.estimates.items():
        b = float(getattr(result.base.magnetics, k))
        interval = f"[{e.low:.4g}, {e.high:.4g}]" if math.isfinite(e.low) else "-"
        lines.append(f"| {k} | {b:.5g} | {e.value:.5g} | {interval} | {e.unit} | {e.status} |")
    lines += ["", "| law | force RMS relative error | inductance RMS error [mH] | L at the face [mH] | mean dL/dz [H/m] |",
              "|---|---|---|---|---|"]
    measured = None
    for label, err in result.errors.items():
        lines.append(f"| {label} | {_get(err, 'force_rms_relative', 100, '%')} | {_get(err, 'inductance_rms', 1e3)} | "
                     f"{_get(err, 'inductance_at_face', 1e3)} | {_get(err, 'mean_dLdz', 1)} |")
        measured = measured or err
    if measured and "measured_inductance_at_face" in measured:
        lines.append(f"| measured | - | - | {1e3 * measured['measured_inductance_at_face']:.1f} | {measured['measured_mean_dLdz']:.3f} |")
    given = [t.kind for t in (result.force, result.inductance) if t is not None]
    tables = "both tables" if len(given) == 2 else f"the {given[0]} table"  # better_on_both: a table not given does not count
    lines.append(f"\nbetter than the base on {tables}: {'yes' if result.better_on_both else 'no'}")
    return "\n".join(lines)


def _get(err: Mapping[str, float], key: str, scale: float, unit: str = "") -> str:
    if key not in err:
        return "-"
    return f"{scale * err[key]:.3g}{' ' + unit if unit else ''}"


def _plot(result: LawFit, path: Path) -> None:
    panels = 2 + bool(result.curve)
    fig, axes = file_figure(1, panels, figsize=(5 * panels, 4))
    zmax = max(float(t.gap.max()) for t in (result.force, result.inductance) if t is not None)
    z = np.linspace(0, zmax, 200)
    # a colour of its own for each curve: the trade-off's ends drawn in the cycle's first
    # colours were the fit's blue
    sets = [("base", result.base, "k", "--"), ("fit", result.params, "tab:blue", "-")]
    if result.curve:
        for row, colour in zip((result.curve[0], result.curve[-1]), ("tab:green", "tab:orange"), strict=True):
            label = "force only" if row["weight"] == 0 else f"inductance weight {row['weight']:g}"
            p = _with_law(result.base, law_name(result.base), row, label)
            sets.append((label, p, colour, ":"))
    for label, p, colour, style in sets:
        L, F1 = law_values(p, z)
        axes[0].plot(1e3 * z, np.abs(F1), color=colour, linestyle=style, label=label)
        axes[1].plot(1e3 * z, 1e3 * L, color=colour, linestyle=style, label=label)
    if result.force is not None:
        axes[0].plot(1e3 * result.force.gap, result.force.values, "ko", ms=3, label="force table")
    if result.inductance is not None:
        axes[1].plot(1e3 * result.inductance.gap, 1e3 * result.inductance.values, "ko", ms=3, label="inductance table")
    axes[0].set(xlabel="gap [mm]", ylabel="|F| / i^2 [N/A^2]", title="force per ampere squared")
    axes[1].set(xlabel="gap [mm]", ylabel="L [mH]", title="inductance")
    if result.curve:
        f = [100 * r["force_rms_relative"] for r in result.curve]
        li = [1e3 * r["inductance_rms"] for r in result.curve]
        axes[2].plot(f, li, "o-")
        for r, x, y in zip(result.curve, f, li, strict=True):
            axes[2].annotate(f"w={r['weight']:g}", (x, y), xytext=(4, 4), textcoords="offset points", fontsize=7)
        axes[2].set(xlabel="force RMS relative error [%]", ylabel="inductance RMS error [mH]",
                    title="one law, both tables: the trade-off")
    for a in axes:
        a.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def write_law_report(result: LawFit, out: str | os.PathLike[str], command: str = "") -> list[Path]:
    """``report.md``, ``results.json`` and ``law_fit.png`` into the folder ``out``, all or nothing."""
    from .report import write_folder

    fields = list(_start(result.base, law_name(result.base)))

    def render(tmp: Path) -> None:
        _plot(result, tmp / "law_fit.png")
        text = [f"# Law fit: {markdown_cell(result.params.name)}", "", "```", command, "```", "", summary(result), ""]
        if result.curve:
            text += ["## Trade-off over the inductance weight", "",
                     "| weight | force RMS relative error | inductance RMS error [mH] | "
                     + " | ".join(f"{k} [{LAW_UNITS[k]}]" if LAW_UNITS.get(k) else k for k in fields) + " |",
                     "|---|---|---|" + "---|" * len(fields)]
            for r in result.curve:
                text.append(f"| {r['weight']:g} | {100 * r['force_rms_relative']:.1f} % | {1e3 * r['inductance_rms']:.2f} | "
                            + " | ".join(f"{r[k]:.4g}" for k in fields) + " |")
        text += ["", "![law fit](law_fit.png)", ""]
        (tmp / "report.md").write_text("\n".join(text), encoding="utf-8")
        (tmp / "results.json").write_text(json_text({**result.fit_record(command), "tradeoff": result.curve}),
                                          encoding="utf-8")

    return write_folder(out, render)
