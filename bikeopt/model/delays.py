"""Named sensory channels and their delays (thesis 3.3.2, docs/conventions.md "Sensory delays")."""

from __future__ import annotations

from dataclasses import dataclass

from bikeopt.errors import BikeoptInputError, require_finite

LATERAL_CHANNELS = ("phidot", "deltadot", "phi", "delta", "psi", "T_delta")
"""Sensed signals of the lateral problem, in the order of docs/conventions.md."""

STEERING_CHANNELS = ("phidot", "deltadot", "phi", "delta", "T_delta")
"""Sensed signals of the chapter-4 (steering perturbation) problem."""

CHANNEL_UNITS = {"phidot": "rad/s", "deltadot": "rad/s", "phi": "rad", "delta": "rad",
                 "psi": "rad", "T_delta": "N m"}

THESIS_DELAYS = {"phidot": 0.050, "deltadot": 0.025, "phi": 0.200, "delta": 0.025,
                 "psi": 0.200, "T_delta": 0.025}
"""Channel delays [s]: vestibular 50 ms, muscle spindles and Golgi tendon organs 25 ms, vision
200 ms (thesis 3.3.2)."""

SOURCES = {"phidot": "vestibular", "deltadot": "muscle spindles", "phi": "vision",
           "delta": "muscle spindles", "psi": "vision", "T_delta": "Golgi tendon organs"}


@dataclass(frozen=True)
class DelaySet:
    """Delays of a set of sensory channels.

    Attributes
    ----------
    channels : tuple of str
        Channel names, in the order the rider senses them.
    seconds : tuple of float
        Delay of each channel [s], same order.
    """

    channels: tuple
    seconds: tuple

    def __post_init__(self):
        if len(self.channels) != len(self.seconds):
            raise BikeoptInputError("delays", dict(zip(self.channels, self.seconds, strict=False)),
                                    "one delay per channel")
        for name, d in zip(self.channels, self.seconds, strict=True):
            require_finite(f"delay of {name}", d)
            if d < 0:
                raise BikeoptInputError(f"delay of {name}", d, "a delay >= 0 s")

    @classmethod
    def from_dict(cls, delays: dict, channels=LATERAL_CHANNELS) -> DelaySet:
        """Delays given by channel name, in the order of ``channels``.

        Parameters
        ----------
        delays : dict of str -> float
            Delay of each channel [s]; exactly the channels of ``channels``.
        channels : sequence of str
            Channel order (default :data:`LATERAL_CHANNELS`).

        Returns
        -------
        DelaySet

        Raises
        ------
        BikeoptInputError
            If a channel is missing or ``delays`` names a channel not in ``channels``.
        """
        missing = [c for c in channels if c not in delays]
        if missing:
            raise BikeoptInputError("delays", delays, f"a delay for every channel {channels}")
        extra = [c for c in delays if c not in channels]
        if extra:
            raise BikeoptInputError("delays", extra, f"only channels {channels}")
        return cls(tuple(channels), tuple(float(delays[c]) for c in channels))

    @classmethod
    def zero(cls, channels=LATERAL_CHANNELS) -> DelaySet:
        """No delay on any channel.

        Parameters
        ----------
        channels : sequence of str
            Channel names (default :data:`LATERAL_CHANNELS`).

        Returns
        -------
        DelaySet
        """
        return cls(tuple(channels), tuple(0.0 for _ in channels))

    @classmethod
    def thesis(cls, channels=LATERAL_CHANNELS) -> DelaySet:
        """The thesis's delays (:data:`THESIS_DELAYS`, thesis 3.3.2) for ``channels``.

        Parameters
        ----------
        channels : sequence of str
            Channel names, each a key of :data:`THESIS_DELAYS` (default
            :data:`LATERAL_CHANNELS`).

        Returns
        -------
        DelaySet
        """
        return cls.from_dict({c: THESIS_DELAYS[c] for c in channels}, channels)

    def as_dict(self) -> dict:
        """Channel name -> delay [s], in channel order."""
        return dict(zip(self.channels, self.seconds, strict=True))

    def steps(self, dt: float) -> tuple[int, ...]:
        """Delays in whole steps of ``dt`` [s]; a delay that is not a whole number is an error.

        Parameters
        ----------
        dt : float
            Sample interval [s].

        Returns
        -------
        tuple of int
            ``round(delay / dt)`` per channel, in channel order.

        Raises
        ------
        BikeoptInputError
            If a delay is not a whole number of steps (to 1e-9 relative).
        """
        whole, frac = self.split(dt)
        for name, d, f in zip(self.channels, self.seconds, frac, strict=True):
            if f > 0:
                raise BikeoptInputError(f"delay of {name}", d,
                                        f"a whole number of time steps of {dt} s")
        return whole

    def split(self, dt: float) -> tuple[tuple[int, ...], tuple[float, ...]]:
        """Delays as whole steps plus a fraction of a step: ``d = (m + f) dt``, ``0 <= f < 1``.

        A delay within 1e-9 relative of a whole number of steps has ``f = 0`` exactly, so
        whole-step delays keep the exact delay lines of :meth:`steps`.

        Parameters
        ----------
        dt : float
            Sample interval [s].

        Returns
        -------
        m : tuple of int
            Whole steps per channel.
        f : tuple of float
            Fraction of a step per channel [-].
        """
        whole, frac = [], []
        for d in self.seconds:
            n = round(d / dt)
            if abs(n * dt - d) <= 1e-9 * max(1.0, d):
                whole.append(int(n))
                frac.append(0.0)
            else:
                m = int(d // dt)
                whole.append(m)
                frac.append(float(d / dt - m))
        return tuple(whole), tuple(frac)
