"""MagLevTwoCoil-v0: the ball under one core with two driven windings (seed 000's coupled coils)."""

from __future__ import annotations

from .maglev_env import MagLevEnv
from .vector_env import MagLevVectorEnv

__all__ = ["MagLevTwoCoilEnv", "MagLevTwoCoilVectorEnv"]


class MagLevTwoCoilEnv(MagLevEnv):
    """A steel ball under an electromagnet with two windings on one core: hold it at a
    reference gap.

    ## Description

    Seed 000's magnetically coupled coils (:mod:`maglev_gym.physics.two_coil`): a bias
    winding (1) and a control winding (2) share the core, ``L1(z) = L_l1 + L(z)``,
    ``L2(z) = L_l2 + n^2 L(z)``, ``M12(z) = n L(z)``; the force is ``1/2 L'(z) i_m^2`` with
    the magnetizing current ``i_m = i1 + n i2``. Each winding has its own PWM bridge on the one
    supply, ``u_k = E w_k``. The ``mls`` parameter set splits the INTECO MLS coil into a bias
    winding with 3/4 of its turns and copper (3.63 ohm) and a control winding with 1/4 (1.21
    ohm, a quarter of the coil's time constant); each alone drives the coil's full
    ampere-turns. State ``(z, v, i1, i2)``.

    ## Action Space

    ``Box(0, 1, (2,), float32)``: the two windings' duties (clipped, PWM-rounded, optionally
    delayed, as in ``MagLev-v0``); ``drive={"bipolar": True}`` gives ``Box(-1, 1, (2,))``.

    ## Observation Space

    ``obs_mode="sensor"``: ``Box(-1, 1, (10,))`` ``[V/v_range, V_prev/v_range,
    i1_meas/i_range, i2_meas/i2_range, 2 r/z_max - 1, V_nom(r)/v_range, 2 w1_prev - 1,
    2 w2_prev - 1, I, e_V]``: ``MagLev-v0``'s components with winding 2's measured current
    (range ``1.5 E / R2``) and previous command (a bipolar drive's commands are ``w1_prev``,
    ``w2_prev`` themselves). ``obs_mode="state"``: ``Box(-1, 1, (5,))``
    ``[2 z/z_max - 1, v/v_scale, i1/i_range, i2/i2_range, 2 r/z_max - 1]``.

    ## Rewards, Starting State, Episode End

    As ``MagLev-v0``; the chatter term is both windings' mean, ``(|dw1| + |dw2|) / 2``. The ball
    starts at rest with both windings at the one duty that holds it.
    ``reset(options={"state": (z, v, i1, i2)})`` sets the state.

    ## Arguments

    ``MagLev-v0``'s keyword arguments; ``preset`` names a two-coil parameter set
    (:func:`maglev_gym.physics.two_coil.two_coil_preset`: ``"mls"``). ``effects`` accepts
    every effect but ``eddy`` (the model's second winding is the control winding here; ``"all"``
    leaves it out). Under the default randomisation ``power_stage``'s 2 A limit (the one-coil
    ``mls`` drive's) is too low for the heavy corners, so it (and ``"all"``) is refused naming
    the limit; ``effects={"power_stage": {"current_limit": 3.0}}`` runs (docs/effects.md). The
    step ``info`` adds ``current2``, ``duty2`` and ``voltage2`` (and with ``thermal`` the one
    thermal mass's ``temperature`` [C], as ``MagLev-v0``'s).

    ## Version History

    * v0: the first version (maglev-gym 0.1.0).
    """

    TWO_COIL = True


class MagLevTwoCoilVectorEnv(MagLevVectorEnv):
    """``num_envs`` independent MagLevTwoCoil-v0 members (see :class:`MagLevTwoCoilEnv` and
    :class:`~maglev_gym.envs.MagLevVectorEnv`); ``actions`` have shape ``(N, 2)``."""

    TWO_COIL = True
