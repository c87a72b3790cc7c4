"""maglev-gym: a steel ball under an electromagnet, as Gymnasium environments.

``maglev_gym.physics`` holds the plant alone; importing the package also registers the
Gymnasium environments (``MagLev-v0``) once the env module exists.
"""

from . import physics

__version__ = "0.1.0"
__all__ = ["physics", "__version__"]
