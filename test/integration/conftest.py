"""Fixtures of the integration tier: ``pair_factory`` (a FRI client core and the robot
emulator over UDP, :mod:`fri_pair`) for any test that asks for it."""
from fri_pair import pair_factory  # noqa: F401  (registered as a fixture)
