"""The coupled-coil plant: two driven windings on one core (seed 000's last equation).

Seed 000 ends with the kinetic co-energy of magnetically coupled coils,
``T = 1/2 [q1' q2'] [[L1, M12], [M12, L2]] [q1' q2']^T + 1/2 m z'^2``. With the T-equivalent of
:mod:`.effects` (a magnetizing branch that carries ``i_m = i1 + n i2`` and has the law
``L(z)``, plus each winding's leakage) the inductances are ``L1(z) = L_l1 + L(z)``,
``L2(z) = L_l2 + n^2 L(z)``, ``M12(z) = n L(z)``, and Lagrange's equations give

    d/dt(lambda_k) = u_k - R_k i_k,   lambda = [[L1, M12], [M12, L2]] [i1, i2]
    m dv/dt = m g + 1/2 [i1, i2] dL/dz [i1, i2]^T = m g + 1/2 L'(z) i_m^2

(the compiled model's :func:`~.model.full_derivatives` with ``driven2``). Each winding has
its own PWM duty on the one supply: ``u_k = E w_k + u_offset``.

The parameter set :data:`TWO_COIL_PRESETS` ``["mls"]`` is derived from the ``mls`` preset
(INTECO MLS, plant-data.md entry 1): its winding's copper divided between a *bias* winding (3/4
of the turns and of the copper) and a *control* winding (1/4 of each) on the same bobbin, so
that each alone drives the full coil's ampere-turns at full duty. A winding with a fraction
``t`` of the turns and ``f`` of the copper has ``t^2 / f`` of the coil's resistance and
``t^2`` of its inductance; the windings' leakage is 10 % of each one's inductance at the nominal
gap (coupling 0.9: chosen, as for two sections side by side on one bobbin). The control winding's time
constant is 1/4 of the coil's, the bias winding's 3/4.
"""

from __future__ import annotations

from ..checks import check_number
from .params import PRESETS, PlantParams, SecondWinding

__all__ = ["TWO_COIL_PRESETS", "two_coil_preset", "two_coil_preset_names", "split_winding"]

#: Share of the coil's turns and copper in the bias winding (winding 1); the rest is winding 2.
BIAS_SHARE = 0.75
#: Leakage of each winding, as a fraction of its inductance at the nominal gap.
LEAKAGE = 0.10


def split_winding(p: PlantParams, bias_share: float = BIAS_SHARE, leakage: float = LEAKAGE) -> PlantParams:
    """A one-coil plant's winding split into two on the same bobbin: winding 1 with
    ``bias_share`` of the turns and copper, winding 2 with the rest (module docstring)."""
    bias_share = check_number("bias_share", bias_share, 0.0, 1.0, lo_open=True, hi_open=True)
    leakage = check_number("leakage", leakage, 0.0, 1.0, hi_open=True)
    t1 = f1 = bias_share
    t2 = f2 = 1.0 - bias_share
    law = p.magnetics
    fields = law.RECORD_FIELDS
    L_nom = float(law.coefficients(float(p.z_nominal))[0])
    L_leak = leakage * L_nom  # of the full coil; each winding's is its turns^2 times this
    # the magnetizing law referred to winding 1: t1^2 (L(z) - L_leak); the constant part of
    # the law carries the leakage that moved out of it
    inf_name = next(own for own, rec in fields.items() if rec == "L_inf")
    scaled = {own: getattr(law, own) * t1 * t1 for own, rec in fields.items() if rec in ("L_inf", "L0")}
    scaled[inf_name] = (getattr(law, inf_name) - L_leak) * t1 * t1
    ep = p.effect_params
    return p.replace(
        name=f"{p.name}-2coil",
        R=float(p.R) * t1 * t1 / f1,
        magnetics=law.replace(**scaled),
        # the core's saturation flux is the iron's: its flux linkage referred to winding 1's turns
        effect_params=ep.replace(saturation_flux=float(ep.saturation_flux) * t1),
        second_winding=SecondWinding(
            R=float(p.R) * t2 * t2 / f2, turns_ratio=t2 / t1, leakage1=t1 * t1 * L_leak, leakage2=t2 * t2 * L_leak,
        ),
        source=(f"derived from preset {p.name!r} ({p.source}): its winding split into a bias winding "
                f"({bias_share:.0%} of turns and copper) and a control winding; leakage {leakage:.0%} (maglev_gym.physics.two_coil)"),
    )


TWO_COIL_PRESETS: dict[str, PlantParams] = {"mls": split_winding(PRESETS["mls"])}


def two_coil_preset_names() -> list[str]:
    """Names accepted by :func:`two_coil_preset`."""
    return list(TWO_COIL_PRESETS)


def two_coil_preset(name: str = "mls") -> PlantParams:
    """The two-coil parameter set called ``name`` (``mls``: the INTECO MLS coil split in two)."""
    if not isinstance(name, str):
        raise TypeError(f"two-coil preset must be a name {two_coil_preset_names()}, got {name!r}")
    try:
        return TWO_COIL_PRESETS[name]
    except KeyError:
        from .preset_file import is_preset_path

        note = " (a preset file describes a one-coil plant: the two-coil plant has built-in presets only)" if is_preset_path(name) else ""
        raise ValueError(f"unknown two-coil preset {name!r}{note}; valid: {two_coil_preset_names()}") from None
