"""The error a command raises for bad input: ``replicate`` prints it on one line, exit 2."""


class UsageError(Exception):
    """Bad input that is the user's to fix; the message names the problem and the fix."""
