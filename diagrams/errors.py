"""The error a bad scenario raises, in a module of its own so any scenario reader can raise it."""


class ScenarioError(ValueError):
    """A scenario file or override that cannot be used; the message names file and field."""
