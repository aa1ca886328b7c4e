"""Errors that reach users: each names the item at fault, what was expected and the fix."""


class OcframeError(ValueError):
    """Bad input: a model, problem or option that ocframe cannot use as given."""


class PluginError(OcframeError):
    """A plugin that cannot be found, is provided twice, or does not follow its protocol."""
