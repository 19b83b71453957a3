"""Errors that reach users as one line (no traceback)."""


class MasticError(Exception):
    """A user-facing error: bad input or an impossible request. Printed as one line."""


class ConfigError(MasticError):
    """A scene or protocol configuration key has a bad value.

    The message names the key, the value given and what is allowed; a value of None (TOML
    has no null, so a key that was not given) reads "is missing".
    """

    def __init__(self, key: str, value, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key} is missing: {allowed}" if value is None else f"{key} = {value!r}: {allowed}")


class NumericalError(MasticError):
    """The simulation blew up (non-finite state, runaway overlap, time step above critical).

    The message names the step, the body and the contact involved.
    """


class CapacityError(Exception):
    """Internal: a fixed-size table (neighbour list) is too small; the solver grows it."""

    def __init__(self, what: str, needed: int, capacity: int):
        self.what, self.needed, self.capacity = what, needed, capacity
        super().__init__(f"{what} needs {needed} entries, capacity {capacity}")
