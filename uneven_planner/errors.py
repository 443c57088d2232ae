"""Errors a user can cause; the CLI turns each into a one-line message and a non-zero exit."""


class UserError(Exception):
    """Bad input from the user (a file, an option, a goal); its str is the whole message."""
